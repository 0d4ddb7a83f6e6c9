use crate::procedure::{Procedure, StoredProcedure};
use crate::report::{BASELINE, Crossing, CusumSignal, GroupStats, Report};

/// Colour of a procedure's point by outcome.
fn outcome_colour(outcome: &str) -> &'static str {
    match outcome {
        "success" => "#2a9d4a",
        "arterial_puncture" => "#c0392b",
        "pneumothorax" => "#8e44ad",
        _ => "#7f8c8d",
    }
}

/// `text` safe inside XML/HTML text and attribute values.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Round tick positions covering `lo..=hi` (about five, at 1, 2 or 5 × 10^k).
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).max(1e-9);
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let start = (lo / step).floor() as i64;
    let end = (hi / step).ceil() as i64;
    (start..=end).map(|k| k as f64 * step).collect()
}

/// A horizontal reference line: value, label, colour.
pub struct RefLine {
    /// Where, in the plot's units.
    pub y: f64,
    /// Its label at the right.
    pub label: String,
    /// Stroke colour.
    pub colour: &'static str,
}

/// The size of a plot and the margins around its drawing area, px.
const WIDTH: f64 = 740.0;
const HEIGHT: f64 = 260.0;
const LEFT: f64 = 62.0;
const RIGHT: f64 = 205.0;
const TOP: f64 = 30.0;
const BOTTOM: f64 = 42.0;
/// The drawing area's width and height, px.
const PLOT_W: f64 = WIDTH - LEFT - RIGHT;
const PLOT_H: f64 = HEIGHT - TOP - BOTTOM;

/// A plot's scales: procedures 1..=n across, `y0..=y1` (round ticks `ys`) up.
struct Frame {
    /// Procedures across (at least 1).
    n: usize,
    /// The y ticks, bottom to top.
    ys: Vec<f64>,
    /// The lowest and the highest y drawn.
    y0: f64,
    y1: f64,
}

impl Frame {
    /// The scales covering `values`, `refs` and 0..=1.
    fn new(values: &[Option<f64>], refs: &[RefLine]) -> Self {
        let mut lo = 0.0f64;
        let mut hi = 1.0f64;
        for v in values.iter().flatten().chain(refs.iter().map(|r| &r.y)) {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        let ys = ticks(lo, hi);
        let (y0, y1) = (
            ys.first().copied().unwrap_or(lo),
            ys.last().copied().unwrap_or(hi),
        );
        Self {
            n: values.len().max(1),
            ys,
            y0,
            y1,
        }
    }

    /// Where procedure `x` (1-based) is across, px.
    fn x(&self, x: f64) -> f64 {
        LEFT + (x - 0.5) / self.n as f64 * PLOT_W
    }

    /// Where `y` is down, px.
    fn y(&self, y: f64) -> f64 {
        TOP + (self.y1 - y) / (self.y1 - self.y0).max(1e-9) * PLOT_H
    }
}

/// One plot: the value after each procedure (x = 1..n), points coloured per procedure,
/// joined by a line when `join`; `refs` drawn across.
pub fn svg_chart(
    title: &str,
    y_label: &str,
    values: &[Option<f64>],
    colours: &[&str],
    refs: &[RefLine],
    join: bool,
) -> String {
    let frame = Frame::new(values, refs);
    let t = escape(title);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{WIDTH}\" height=\"{HEIGHT}\" viewBox=\"0 0 {WIDTH} {HEIGHT}\" role=\"img\" aria-label=\"{t}\">\n\
         <style>.t {{ font: bold 14px sans-serif; }} .a {{ font: 11px sans-serif; }}</style>\n\
         <text x=\"{LEFT}\" y=\"18\" class=\"t\">{t}</text>\n\
         <rect x=\"{LEFT}\" y=\"{TOP}\" width=\"{PLOT_W}\" height=\"{PLOT_H}\" fill=\"none\" stroke=\"#999\"/>\n"
    );
    s.push_str(&axes(&frame, y_label));
    s.push_str(&ref_lines(&frame, refs));
    if join {
        s.push_str(&curve(&frame, values));
    }
    s.push_str(&points(&frame, values, colours));
    s.push_str("</svg>\n");
    s
}

/// The y grid with its ticks, the procedure numbers across (about 20 at most) and both axes'
/// labels.
fn axes(frame: &Frame, y_label: &str) -> String {
    let mut s = String::new();
    for y in &frame.ys {
        let py = frame.y(*y);
        s.push_str(&format!(
            "<line x1=\"{LEFT}\" y1=\"{py:.1}\" x2=\"{:.1}\" y2=\"{py:.1}\" stroke=\"#e5e5e5\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" class=\"a\" text-anchor=\"end\">{}</text>\n",
            LEFT + PLOT_W,
            LEFT - 6.0,
            py + 4.0,
            fmt_tick(*y)
        ));
    }
    let n = frame.n;
    let every = n.div_ceil(20);
    for i in (1..=n).filter(|i| (i - 1) % every == 0 || *i == n) {
        let px = frame.x(i as f64);
        s.push_str(&format!(
            "<text x=\"{px:.1}\" y=\"{:.1}\" class=\"a\" text-anchor=\"middle\">{i}</text>\n",
            TOP + PLOT_H + 16.0
        ));
    }
    s.push_str(&format!(
        "<text x=\"{:.1}\" y=\"{:.1}\" class=\"a\" text-anchor=\"middle\">procedure</text>\n\
         <text x=\"14\" y=\"{:.1}\" class=\"a\" text-anchor=\"middle\" transform=\"rotate(-90 14 {:.1})\">{}</text>\n",
        LEFT + PLOT_W / 2.0,
        HEIGHT - 6.0,
        TOP + PLOT_H / 2.0,
        TOP + PLOT_H / 2.0,
        escape(y_label)
    ));
    s
}

/// The dashed reference lines with their labels at the right.
fn ref_lines(frame: &Frame, refs: &[RefLine]) -> String {
    let mut s = String::new();
    for r in refs {
        let py = frame.y(r.y);
        s.push_str(&format!(
            "<line x1=\"{LEFT}\" y1=\"{py:.1}\" x2=\"{:.1}\" y2=\"{py:.1}\" stroke=\"{c}\" stroke-dasharray=\"6 4\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" class=\"a\" fill=\"{c}\">{}</text>\n",
            LEFT + PLOT_W,
            LEFT + PLOT_W + 6.0,
            py + 4.0,
            escape(&r.label),
            c = r.colour
        ));
    }
    s
}

/// The line through the values there are (nothing without any).
fn curve(frame: &Frame, values: &[Option<f64>]) -> String {
    let mut d = String::new();
    for (i, v) in values.iter().enumerate() {
        if let Some(v) = v {
            let cmd = if d.is_empty() { 'M' } else { 'L' };
            d.push_str(&format!(
                "{cmd}{:.1},{:.1} ",
                frame.x(i as f64 + 1.0),
                frame.y(*v)
            ));
        }
    }
    if d.is_empty() {
        return d;
    }
    format!(
        "<path d=\"{}\" fill=\"none\" stroke=\"#34495e\" stroke-width=\"1.5\"/>\n",
        d.trim_end()
    )
}

/// A point per value, coloured by `colours` (in order), with its procedure and value as a
/// tooltip.
fn points(frame: &Frame, values: &[Option<f64>], colours: &[&str]) -> String {
    let mut s = String::new();
    for (i, v) in values.iter().enumerate() {
        if let Some(v) = v {
            let colour = colours.get(i).copied().unwrap_or("#34495e");
            s.push_str(&format!(
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"4\" fill=\"{colour}\"><title>procedure {}: {}</title></circle>\n",
                frame.x(i as f64 + 1.0),
                frame.y(*v),
                i + 1,
                fmt_tick(*v)
            ));
        }
    }
    s
}

fn fmt_tick(v: f64) -> String {
    if v == v.round() && v.abs() < 1e6 {
        format!("{v:.0}")
    } else if v.abs() >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

fn pct(x: f64) -> String {
    format!("{:.0} %", 100.0 * x)
}

fn opt_s(x: Option<f64>) -> String {
    x.map(|t| format!("{t:.1} s"))
        .unwrap_or_else(|| "–".to_owned())
}

fn stats_row(name: &str, g: &GroupStats) -> String {
    format!(
        "<tr><th>{}</th><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.2}</td><td>{}</td><td>{:.1}</td></tr>\n",
        escape(name),
        g.n,
        pct(g.success_rate),
        pct(g.complication_rate),
        pct(g.arterial_rate),
        pct(g.pneumothorax_rate),
        g.attempts,
        opt_s(g.time_to_flashback_s),
        g.score
    )
}

/// A signed change, `+3.0` / `−2.5`, with its unit.
fn change(from: f64, to: f64, unit: &str) -> String {
    let d = to - from;
    let sign = if d > 0.0 {
        "+"
    } else if d < 0.0 {
        "−"
    } else {
        "±"
    };
    format!("{sign}{:.1}{unit}", d.abs())
}

/// The trend sentence: the last five against the first five.
fn trend(r: &Report) -> String {
    let (a, b) = (&r.first_five, &r.last_five);
    if r.procedures.len() <= BASELINE {
        return format!(
            "{} procedures so far: the trend against the first {BASELINE} needs more.",
            r.procedures.len()
        );
    }
    let time = match (a.time_to_flashback_s, b.time_to_flashback_s) {
        (Some(x), Some(y)) => format!(
            "time to flashback {x:.1} s → {y:.1} s ({})",
            change(x, y, " s")
        ),
        (None, Some(y)) => {
            format!("time to flashback – → {y:.1} s (no flashback in the first five)")
        }
        (Some(x), None) => {
            format!("time to flashback {x:.1} s → – (no flashback in the last five)")
        }
        (None, None) => "no flashback in either group".to_owned(),
    };
    format!(
        "Last {BASELINE} against the first {BASELINE}: mean score {:.1} → {:.1} ({}), needle passes {:.2} → {:.2} ({}), {time}, success {} → {}, complications {} → {}.",
        a.score,
        b.score,
        change(a.score, b.score, ""),
        a.attempts,
        b.attempts,
        change(a.attempts, b.attempts, ""),
        pct(a.success_rate),
        pct(b.success_rate),
        pct(a.complication_rate),
        pct(b.complication_rate),
    )
}

/// The report page. `source` names the database (shown in the header), `generated_at` the
/// time it was made.
///
/// The report as one self-contained HTML page: inline CSS, the plots as inline SVG (no
/// scripts, no files beside it, nothing fetched).
pub fn report_html(r: &Report, source: &str, generated_at: &str) -> String {
    let colours: Vec<&str> = r
        .procedures
        .iter()
        .map(|p| outcome_colour(&p.procedure.outcome))
        .collect();
    [
        head(&r.trainee),
        intro(r, source, generated_at),
        format!("<h2>Trend</h2>\n<p>{}</p>\n\n", escape(&trend(r))),
        rates_table(r),
        learning_curves(r, &colours),
        cusum_section(r, &colours),
        procedures_table(r),
        "</body>\n</html>\n".to_owned(),
    ]
    .concat()
}

/// The page's head (title, inline style sheet) and the opening of its body.
fn head(trainee: &str) -> String {
    format!(
        r#"<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>clem training record: {trainee}</title>
<style>
body {{ font-family: sans-serif; margin: 2em auto; max-width: 60em; color: #222; line-height: 1.4; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; }}
th, td {{ border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }}
th {{ background: #f4f4f4; }}
svg {{ display: block; margin: 0.5em 0 1.5em; }}
svg .t {{ font-size: 14px; font-weight: bold; }}
svg .a {{ font-size: 11px; }}
code, pre {{ background: #f6f6f6; }}
.legend span {{ margin-right: 1.2em; }}
</style>
</head>
<body>
"#,
        trainee = escape(trainee)
    )
}

/// The heading: whose record, how many procedures over which dates, from which database,
/// made when and by which clem; the points' colour legend.
fn intro(r: &Report, source: &str, generated_at: &str) -> String {
    let started = |p: Option<&StoredProcedure>| p.map(|p| escape(&p.procedure.started_at));
    let range = match (started(r.procedures.first()), started(r.procedures.last())) {
        (Some(a), Some(b)) => format!(", {a} to {b}"),
        _ => String::new(),
    };
    format!(
        r#"<h1>Training record: {trainee}</h1>
<p>{n} procedures{range}. Records: <code>{source}</code>; report made {generated_at} by clem {version}.</p>
<p class="legend">Points by outcome: <span style="color:#2a9d4a">● success</span><span style="color:#c0392b">● arterial puncture</span><span style="color:#8e44ad">● pneumothorax</span><span style="color:#7f8c8d">● no vein reached / stopped</span></p>

"#,
        trainee = escape(&r.trainee),
        n = r.procedures.len(),
        source = escape(source),
        generated_at = escape(generated_at),
        version = env!("CARGO_PKG_VERSION"),
    )
}

/// The outcomes and complication rates of all procedures, the first five, those after and
/// the last five.
fn rates_table(r: &Report) -> String {
    format!(
        r#"<h2>Outcomes and complication rates</h2>
<table>
<tr><th></th><th>procedures</th><th>success</th><th>any complication</th><th>arterial puncture</th><th>pneumothorax</th><th>mean needle passes</th><th>mean time to flashback</th><th>mean score</th></tr>
{}{}{}{}</table>

"#,
        stats_row("all", &r.overall),
        stats_row(&format!("first {BASELINE}"), &r.first_five),
        stats_row(&format!("after the first {BASELINE}"), &r.after_first_five),
        stats_row(&format!("last {BASELINE}"), &r.last_five),
    )
}

/// The first five's mean `v` as a reference line, when there is one.
fn baseline_ref(first_five: &GroupStats, v: Option<f64>, unit: &str) -> Vec<RefLine> {
    match (first_five.n, v) {
        (0, _) | (_, None) => Vec::new(),
        (_, Some(v)) => vec![RefLine {
            y: v,
            label: format!("first {BASELINE} (mean): {}{unit}", fmt_tick(v)),
            colour: "#2980b9",
        }],
    }
}

/// The learning curves: time to flashback, needle passes and score per procedure, each
/// against the first five's mean.
fn learning_curves(r: &Report, colours: &[&str]) -> String {
    let each = |value: fn(&Procedure) -> Option<f64>| -> Vec<Option<f64>> {
        r.procedures.iter().map(|p| value(&p.procedure)).collect()
    };
    let f = &r.first_five;
    let charts = [
        svg_chart(
            "Time to flashback",
            "s",
            &each(|p| p.time_to_flashback_s),
            colours,
            &baseline_ref(f, f.time_to_flashback_s, " s"),
            false,
        ),
        svg_chart(
            "Needle passes",
            "passes",
            &each(|p| Some(f64::from(p.attempts))),
            colours,
            &baseline_ref(f, Some(f.attempts), ""),
            false,
        ),
        svg_chart(
            "Score",
            "score",
            &each(|p| Some(p.score)),
            colours,
            &baseline_ref(f, Some(f.score), ""),
            false,
        ),
    ];
    format!("<h2>Learning curves</h2>\n{}\n", charts.concat())
}

/// The CUSUM's decision limits as reference lines: h1, zero, and −k·h0 down to below the
/// curve's lowest point (at least −h0, at most −20·h0).
fn cusum_refs(r: &Report) -> Vec<RefLine> {
    let (h0, h1) = (r.cusum_params.h0(), r.cusum_params.h1());
    let mut refs = vec![
        RefLine {
            y: h1,
            label: format!("h1 = {h1:.2} (unacceptable)"),
            colour: "#c0392b",
        },
        RefLine {
            y: 0.0,
            label: "0".to_owned(),
            colour: "#999999",
        },
    ];
    let lowest = r.cusum.iter().copied().fold(0.0f64, f64::min);
    let mut k = 1.0;
    while k == 1.0 || -k * h0 >= lowest - h0 * 0.999 {
        refs.push(RefLine {
            y: -k * h0,
            label: format!("−{k:.0}·h0 = {:.2} (acceptable)", -k * h0),
            colour: "#2a9d4a",
        });
        k += 1.0;
        if k > 20.0 {
            break;
        }
    }
    refs
}

/// What the CUSUM curve has signalled: each crossing of a limit in order, and where it ends.
fn cusum_verdict(r: &Report) -> String {
    let c = &r.cusum_params;
    let n = r.procedures.len();
    let mut events: Vec<String> = r
        .crossings
        .iter()
        .map(|x| match *x {
            Crossing::AboveH1(i) => format!(
                "rose above h1 at procedure {i} (failure rate signalled as no better than the unacceptable {})",
                pct(c.unacceptable)
            ),
            Crossing::BackBelowH1(i) => format!("fell back below h1 at procedure {i}"),
            Crossing::BelowMinusH0 { at, k } => format!(
                "fell below −{k}·h0 at procedure {at} (failure rate signalled as no worse than the acceptable {})",
                pct(c.acceptable)
            ),
        })
        .collect();
    let last_value = r.cusum.last().copied().unwrap_or(0.0);
    if events.is_empty() {
        return format!(
            "The curve has crossed neither limit yet: no decision (C = {last_value:.3} after {n} procedures)."
        );
    }
    let first = events.remove(0);
    let rest = if events.is_empty() {
        String::new()
    } else {
        format!("; then it {}", events.join("; "))
    };
    format!(
        "The curve {first}{rest}. C = {last_value:.3} after {n} procedures{}.",
        match r.signal {
            Some(CusumSignal::Unacceptable(_)) if last_value < c.h1() => ", below h1",
            _ => "",
        }
    )
}

/// The CUSUM of failures: the method and its parameters, the chart, and its verdict.
fn cusum_section(r: &Report, colours: &[&str]) -> String {
    let c = &r.cusum_params;
    let values: Vec<Option<f64>> = r.cusum.iter().map(|v| Some(*v)).collect();
    format!(
        r#"<h2>CUSUM of failures</h2>
<p>Bolsin &amp; Colson, "The use of the Cusum technique in the assessment of trainee competence in new procedures", Int J Qual Health Care 2000;12:433–8. A failure is any outcome other than success. Acceptable failure rate p0 = {p0}, unacceptable p1 = {p1}, risks α = {alpha}, β = {beta}:</p>
<pre>P  = ln(p1/p0)            = {pp:.4}
Q  = ln((1−p0)/(1−p1))    = {qq:.4}
s  = Q/(P+Q)              = {s:.4}   (a success subtracts s, a failure adds 1 − s)
h0 = ln((1−α)/β)/(P+Q)    = {h0:.4}  (lower limits −h0, −2·h0, …: acceptable)
h1 = ln((1−β)/α)/(P+Q)    = {h1:.4}  (upper limit h1: unacceptable)
C_n = C_(n−1) + x_n − s,  C_0 = 0,  x_n = 1 for a failure</pre>
{chart}<p>{verdict}</p>

"#,
        p0 = pct(c.acceptable),
        p1 = pct(c.unacceptable),
        alpha = c.alpha,
        beta = c.beta,
        pp = c.p(),
        qq = c.q(),
        s = c.s(),
        h0 = c.h0(),
        h1 = c.h1(),
        chart = svg_chart(
            "CUSUM of failures",
            "cumulative sum",
            &values,
            colours,
            &cusum_refs(r),
            true
        ),
        verdict = cusum_verdict(r),
    )
}

/// Every procedure in order with its outcome, counts, time, score and the CUSUM after it,
/// and what the columns mean.
fn procedures_table(r: &Report) -> String {
    let mut rows = String::new();
    for (i, (p, cs)) in r.procedures.iter().zip(&r.cusum).enumerate() {
        let q = &p.procedure;
        let complications = if q.complications.is_empty() {
            "none".to_owned()
        } else {
            q.complications.join(", ")
        };
        rows.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{}</td><td style=\"color:{}\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.0}</td><td>{:.3}</td></tr>\n",
            i + 1,
            p.id,
            escape(&q.started_at),
            outcome_colour(&q.outcome),
            escape(&q.outcome),
            escape(&complications),
            q.attempts,
            q.redirections,
            opt_s(q.time_to_flashback_s),
            q.score,
            cs
        ));
    }
    format!(
        r#"<h2>Procedures</h2>
<table>
<tr><th>#</th><th>id</th><th>started (UTC)</th><th>outcome</th><th>complications</th><th>needle passes</th><th>redirections</th><th>time to flashback</th><th>score</th><th>CUSUM</th></tr>
{rows}</table>
<p>Needle passes are skin punctures; time to flashback runs from the first skin contact to the vein's lumen. The score's rules are clem-sim's (docs/scoring.md): 0 unless the vein is reached; 100 minus 15 per extra needle pass, 5 per redirection, 10 for a needle steeper than 45° to the skin, 10 for aiming more than 30° away from the sternal notch.</p>
"#
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_escaped() {
        use crate::procedure::{Procedure, StoredProcedure};
        let p = StoredProcedure {
            id: 1,
            procedure: Procedure {
                trainee: "<b>Ann</b> & co".to_owned(),
                outcome: "success".to_owned(),
                score: 90.0,
                ..Procedure::default()
            },
            log_bytes: None,
            log_path: None,
        };
        let r = Report::new(
            "<b>Ann</b> & co",
            vec![p],
            crate::report::CusumParams::default(),
        );
        let page = r.map(|r| report_html(&r, "x<y", "now")).unwrap_or_default();
        assert!(page.contains("Training record: &lt;b&gt;Ann&lt;/b&gt; &amp; co"));
        assert!(!page.contains("<b>Ann"));
        assert!(page.contains("<code>x&lt;y</code>"));
    }

    #[test]
    fn ticks_cover_the_range() {
        let t = ticks(-2.7, 3.1);
        assert!(t.first().is_some_and(|v| *v <= -2.7));
        assert!(t.last().is_some_and(|v| *v >= 3.1));
        assert!(t.len() >= 4 && t.len() <= 10, "{t:?}");
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }
}
