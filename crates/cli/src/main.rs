//! `clem`: the command-line face of the clem toolkit. Thin: it parses arguments with clap and
//! calls the library crates. Errors are one line on stderr and a non-zero exit.

/// `println!` for what a command prints on stdout: a stdout closed early (`clem … | head`) is
/// an `io::Error` of kind `BrokenPipe`, returned with `?`, on which clem ends quietly
/// ([`stdout_closed`]) instead of panicking.
macro_rules! outln {
    () => {
        $crate::write_stdout(format_args!(""))
    };
    ($($arg:tt)*) => {
        $crate::write_stdout(format_args!($($arg)*))
    };
}

mod bench;
mod deform_cmd;
mod fit_cmd;
mod help;
mod lem_cmd;
mod mesh_cmd;
mod model_args;
mod parse;
mod paths;
mod patient_cmd;
mod phantom_cmd;
mod plot;
mod profile_cmd;
mod progress;
mod records_cmd;
mod render_cmd;
mod sanity;
mod sim_cmd;
mod trace_plot;
mod ultrasound_cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Real-time skin deformation (C-LEM) for haptic medical simulators. Without a command:
/// the trainer window on the built-in phantom (`clem sim`).
#[derive(Debug, Parser)]
#[command(name = "clem", version, about, long_about = None, after_help = TOP_HELP)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

/// The end of `clem --help`: what bare `clem` does, and where to start.
const TOP_HELP: &str = "\
Without a command, `clem` opens the trainer window on the built-in phantom (the mouse is the
stylus), the same as `clem sim`; without a display it says so and points to `clem render` and
`clem sim --headless`. Each command's --help ends with examples.

Examples:
  # The trainer window on the built-in phantom, the mouse as the stylus
  clem
  # A scripted needle insertion without a window, as JSON
  clem sim --headless --script examples/infraclavicular.toml --json
  # The synthetic chest CT, then its skin as a mesh
  clem phantom --out phantom.nii.gz
  clem mesh --ct phantom.nii.gz --iso -300 --skin --out skin.obj";

#[derive(Debug, Subcommand)]
enum Command {
    /// Tabulate a deformation profile w(r) as CSV `r_mm,weight`.
    #[command(after_help = help::PROFILE)]
    Profile(profile_cmd::ProfileArgs),
    /// Solve the discrete Long Element Method on a grid or a mesh for one pressed element.
    #[command(after_help = help::LEM)]
    Lem(lem_cmd::LemArgs),
    /// Deform a mesh by eq. 17 for one contact and write it (same vertex order and faces).
    #[command(after_help = help::DEFORM)]
    Deform(deform_cmd::DeformArgs),
    /// Fit deformation parameters to a measured profile (CSV) or to two scans (rest, pressed).
    #[command(after_help = help::FIT)]
    Fit(fit_cmd::FitArgs),
    /// Extract an isosurface (e.g. the skin at -300 HU) from a CT as a mesh file.
    #[command(after_help = help::MESH)]
    Mesh(mesh_cmd::MeshArgs),
    /// Measure the headline speed figures, each beside its baseline.
    #[command(after_help = help::BENCH)]
    Bench(bench::BenchArgs),
    /// Write the synthetic CT phantom of the right upper chest (and its label map) as NIfTI.
    #[command(after_help = help::PHANTOM)]
    Phantom(phantom_cmd::PhantomArgs),
    /// Generate a patient (a different upper chest per seed, from published anatomy): its
    /// landmarks and measured anatomy, and with --scene its scene folder.
    #[command(after_help = patient_cmd::HELP)]
    Patient(patient_cmd::PatientArgs),
    /// The puncture procedure: headless scripted runs (--headless --script) and replays.
    #[command(after_help = help::SIM)]
    Sim(sim_cmd::SimArgs),
    /// Render a scene offscreen to PNG (skin opacity, stereo, a contact pressing the skin).
    #[command(after_help = help::RENDER)]
    Render(render_cmd::RenderArgs),
    /// A simulated B-mode ultrasound frame from a probe on the skin (pressed, with a needle)
    /// as PNG: short or long axis of the vein, or the needle's plane.
    #[command(after_help = ultrasound_cmd::HELP)]
    Ultrasound(ultrasound_cmd::UltrasoundArgs),
    /// Training records: list procedures, a trainee's report (learning curves, CUSUM),
    /// replay one, export as CSV.
    #[command(after_help = records_cmd::HELP)]
    Records(records_cmd::RecordsArgs),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return clap_error(e),
    };
    let result = match cli.command {
        None => sim_cmd::run_window(&sim_cmd::SimArgs::trainer_defaults(), None),
        Some(Command::Profile(a)) => profile_cmd::run(&a),
        Some(Command::Lem(a)) => lem_cmd::run(&a),
        Some(Command::Deform(a)) => deform_cmd::run(&a),
        Some(Command::Fit(a)) => fit_cmd::run(&a),
        Some(Command::Mesh(a)) => mesh_cmd::run(&a),
        Some(Command::Bench(a)) => bench::run(&a),
        Some(Command::Phantom(a)) => phantom_cmd::run(&a),
        Some(Command::Patient(a)) => patient_cmd::run(&a),
        Some(Command::Sim(a)) => sim_cmd::run(&a),
        Some(Command::Render(a)) => render_cmd::run(&a),
        Some(Command::Ultrasound(a)) => ultrasound_cmd::run(&a),
        Some(Command::Records(a)) => records_cmd::run(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if stdout_closed(&e) => ExitCode::from(STDOUT_CLOSED),
        Err(e) => {
            eprintln!("clem: error: {}", one_line(&render(&e)));
            ExitCode::FAILURE
        }
    }
}

/// The exit status when stdout closed early: 128 + SIGPIPE (13), what a shell reports for a
/// program a closed pipe ended.
const STDOUT_CLOSED: u8 = 141;

/// Writes one line to stdout (see `outln!`).
fn write_stdout(args: std::fmt::Arguments) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)?;
    out.write_all(b"\n")
}

/// Whether `e` is stdout closing under clem (a reader such as `head` that has had enough).
fn stdout_closed(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// Help and version go to stdout as clap renders them; usage errors become one line.
fn clap_error(e: clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp
        | ErrorKind::DisplayVersion
        | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let text = e.render().to_string();
            // An `after_help` ends without a line break.
            match write_stdout(format_args!("{}", text.trim_end_matches('\n'))) {
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
                    ExitCode::from(STDOUT_CLOSED)
                }
                _ => ExitCode::SUCCESS,
            }
        }
        _ => {
            let text = e.render().to_string();
            let text = if e.kind() == ErrorKind::MissingRequiredArgument {
                alternatives(&text)
            } else {
                text
            };
            let message = text
                .split("\n\nUsage:")
                .next()
                .unwrap_or_default()
                .split("\n\nFor more information")
                .next()
                .unwrap_or_default()
                .trim_start_matches("error: ");
            eprintln!("clem: error: {} (see clem --help)", one_line(message));
            ExitCode::from(2)
        }
    }
}

/// clap writes a required group as `<--a <A>|--b <B>>`: this spells it `--a <A> or --b <B>`,
/// so a "required" error names every form that would do.
fn alternatives(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(start) = rest.find("<--") {
        out.push_str(&rest[..start]);
        // The group's closing '>' is the first one not closing a value name inside it.
        let group = &rest[start + 1..];
        let mut depth = 0usize;
        let mut end = None;
        for (i, c) in group.char_indices() {
            match c {
                '<' => depth += 1,
                '>' if depth == 0 => {
                    end = Some(i);
                    break;
                }
                '>' => depth -= 1,
                _ => {}
            }
        }
        let Some(end) = end else {
            out.push_str(&rest[start..]);
            return out;
        };
        out.push('(');
        out.push_str(&group[..end].split('|').collect::<Vec<_>>().join(" or "));
        out.push(')');
        rest = &group[end + 1..];
    }
    out.push_str(rest);
    out
}

/// The error and its causes joined by ": ", leaving out a cause whose text the message
/// before it already includes (library errors name their source in their own message).
fn render(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let part = cause.to_string();
        if text.contains(&part) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&part);
    }
    text
}

/// Collapses line breaks and runs of spaces so an error is exactly one line.
fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::alternatives;

    #[test]
    fn a_required_group_reads_as_alternatives() {
        assert_eq!(
            alternatives("not provided:\n  <--profile <FILE.csv>|--rest <FILE>>\n"),
            "not provided:\n  (--profile <FILE.csv> or --rest <FILE>)\n"
        );
        assert_eq!(
            alternatives("not provided: --out <FILE>"),
            "not provided: --out <FILE>"
        );
    }
}
