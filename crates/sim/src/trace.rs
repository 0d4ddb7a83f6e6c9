use crate::needle::{NeedleEvent, needle_direction};
use crate::session::{Snapshot, ToolMode};
use crate::{SimError, TraceRowError};
use clem_geom::DVec3;
use clem_haptics::{ServoState, ToolState};
use clem_scene::TissueRole;
use crossbeam_channel::{Receiver, Sender};
use std::collections::VecDeque;
use std::io::{BufRead, BufWriter, Write};
use std::path::{Path, PathBuf};

/// The trace's header line: its columns, in order.
pub const TRACE_HEADER: &str = "time_s,tool,depth_mm,force_n,rendered_force_n,tissue,event";

/// Room in the channel of [`TickFacts`], ticks (about 65 s at 1 kHz; the frame loop takes
/// them every frame).
pub const TRACE_CHANNEL: usize = 1 << 16;

/// Something the trace marks on a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TraceEvent {
    /// The needle touched the skin (tenting starts).
    SkinContact,
    /// The skin or a tissue's membrane gave way (the tissue entered; `Skin` for the skin).
    Puncture(TissueRole),
    /// The tip reached bone.
    BoneContact,
    /// The tip entered the vein's lumen: blood in the syringe.
    Flashback,
    /// The tip entered an artery.
    ArterialPuncture,
    /// The tip entered the pleura.
    Pneumothorax,
    /// The needle came out of the skin.
    Withdrawn,
}

impl TraceEvent {
    /// The trace's events for a needle event, in order (at most two; a redirection is not a
    /// trace event: the metrics count it).
    pub fn of(event: &NeedleEvent) -> [Option<TraceEvent>; 2] {
        match *event {
            NeedleEvent::SkinContact { .. } => [Some(Self::SkinContact), None],
            NeedleEvent::SkinPuncture { .. } => [Some(Self::Puncture(TissueRole::Skin)), None],
            NeedleEvent::Entered { role, .. } => [
                Some(Self::Puncture(role)),
                match role {
                    TissueRole::Vein => Some(Self::Flashback),
                    TissueRole::Artery => Some(Self::ArterialPuncture),
                    TissueRole::Lung => Some(Self::Pneumothorax),
                    _ => None,
                },
            ],
            NeedleEvent::BoneContact { .. } => [Some(Self::BoneContact), None],
            NeedleEvent::Withdrawn => [Some(Self::Withdrawn), None],
            NeedleEvent::Redirected { .. } => [None, None],
        }
    }

    /// Writes the event's name (`puncture:vein`, `flashback`, …).
    fn write_name(&self, out: &mut impl Write) -> std::io::Result<()> {
        match self {
            Self::SkinContact => out.write_all(b"skin_contact"),
            Self::Puncture(role) => write!(out, "puncture:{}", role.name()),
            Self::BoneContact => out.write_all(b"bone_contact"),
            Self::Flashback => out.write_all(b"flashback"),
            Self::ArterialPuncture => out.write_all(b"arterial_puncture"),
            Self::Pneumothorax => out.write_all(b"pneumothorax"),
            Self::Withdrawn => out.write_all(b"withdrawn"),
        }
    }

    /// The event a name stands for.
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "skin_contact" => Self::SkinContact,
            "bone_contact" => Self::BoneContact,
            "flashback" => Self::Flashback,
            "arterial_puncture" => Self::ArterialPuncture,
            "pneumothorax" => Self::Pneumothorax,
            "withdrawn" => Self::Withdrawn,
            _ => Self::Puncture(role_named(name.strip_prefix("puncture:")?)?),
        })
    }
}

impl std::fmt::Display for TraceEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut text = Vec::new();
        self.write_name(&mut text).map_err(|_| std::fmt::Error)?;
        f.write_str(&String::from_utf8_lossy(&text))
    }
}

/// The role whose lowercase name is `name`.
fn role_named(name: &str) -> Option<TissueRole> {
    TissueRole::ALL.into_iter().find(|r| r.name() == name)
}

/// What the session did on one tick, as the trace needs it (`Copy`: sent from the servo
/// thread without allocating).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickFacts {
    /// The tool state the session was given (how the frame loop finds the servo's state of
    /// the same tick: the servo publishes exactly this tool).
    pub tool: ToolState,
    /// Needle or finger.
    pub mode: ToolMode,
    /// The tool's travel past the rest skin surface along its axis, mm.
    pub depth_mm: f64,
    /// The unit axis the trace's forces are measured along, pointing against the motion: the
    /// inserted needle's axis (or the tool's, before the puncture) reversed; for the finger,
    /// from the tip to its rest point on the skin (the tool's axis reversed when not pressing).
    pub against: DVec3,
    /// The tissue's force on the tool along `against`, N.
    pub force_n: f64,
    /// The tissue at the needle tip.
    pub tissue: Option<TissueRole>,
    /// The tick's events.
    pub events: [Option<TraceEvent>; 2],
}

impl TickFacts {
    /// The facts of the tick the session just ran: the tool it was given, its snapshot after
    /// the tick and the tick's event.
    pub fn new(tool: &ToolState, s: &Snapshot, event: Option<NeedleEvent>) -> Self {
        let along_tool = -s.direction;
        let against = match s.mode {
            ToolMode::Needle => s.needle_axis.map_or(along_tool, |(_, axis)| -axis),
            ToolMode::Palpate => s
                .skin_contact
                .and_then(|(rest, tip)| (rest - tip).try_normalize())
                .unwrap_or(along_tool),
        };
        Self {
            tool: *tool,
            mode: s.mode,
            depth_mm: s.depth_mm,
            against,
            force_n: s.force_n.dot(against),
            tissue: s.tip_tissue,
            events: event.as_ref().map_or([None, None], TraceEvent::of),
        }
    }
}

/// One row of the trace.
///
/// The force trace: one row per servo tick with what the tissue did and what the device was
/// commanded, as CSV (`docs/trace.md`).
///
/// ```text
/// time_s,tool,depth_mm,force_n,rendered_force_n,tissue,event
/// 1.234000,needle,3.0512,1.52480,0.60992,,
/// 1.235000,needle,3.0612,0.40210,0.16084,skin,puncture:skin
/// ```
///
/// - `time_s`: the servo's time of the tick, s (1 kHz: one row every ≈ 1 ms).
/// - `tool`: `needle`, `finger`, or empty before the session's first tick.
/// - `depth_mm`: the tool's travel past the rest skin surface along its axis, mm (the needle:
///   from the skin point first touched, along the press or, once through, along the insertion
///   axis; the finger: how deep it presses the skin along the skin's normal); 0 while the tool
///   touches nothing.
/// - `force_n`: the tissue's force on the tool along that axis, N, positive against the motion
///   (the needle: resisting insertion; the finger: the skin pushing back).
/// - `rendered_force_n`: the force the servo commanded to the device on that tick (after the
///   haptic mapping and the safety filter), along the same axis, N.
/// - `tissue`: the tissue at the needle tip once it is through the skin (lowercase role name);
///   empty outside the body, while the skin tents, and for the finger.
/// - `event`: empty, or the tick's events joined with `;`: `skin_contact`, `puncture:TISSUE`
///   (the skin or a membrane gives way: `puncture:skin`, `puncture:muscle` for the fascia,
///   `puncture:vein`, …), `bone_contact`, `flashback`, `arterial_puncture`, `pneumothorax`,
///   `withdrawn`. Entering the vein is `puncture:vein;flashback`, the artery
///   `puncture:artery;arterial_puncture`, the pleura `puncture:lung;pneumothorax`.
///
/// The per-tick facts of the session reach the frame thread without allocating on the servo
/// thread: [`crate::SessionField`] sends a [`TickFacts`] (`Copy`) per tick over a bounded
/// channel ([`trace_channel`]), and the frame loop's [`Tracer`] pairs each with the servo's
/// [`ServoState`] of the same tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    /// Servo time, s.
    pub time_s: f64,
    /// Needle or finger; `None` before the session's first tick.
    pub tool: Option<ToolMode>,
    /// Travel past the rest skin surface along the tool's axis, mm.
    pub depth_mm: f64,
    /// The tissue's force along the axis, N, positive against the motion.
    pub force_n: f64,
    /// The force commanded to the device along the same axis, N.
    pub rendered_force_n: f64,
    /// The tissue at the needle tip.
    pub tissue: Option<TissueRole>,
    /// The tick's events, in order.
    pub events: [Option<TraceEvent>; 2],
}

impl TraceRow {
    /// The row's events, in order.
    pub fn events(&self) -> impl Iterator<Item = TraceEvent> + '_ {
        self.events.iter().flatten().copied()
    }

    /// Whether the row carries a `puncture:` event.
    pub fn is_puncture(&self) -> bool {
        self.events().any(|e| matches!(e, TraceEvent::Puncture(_)))
    }

    /// Writes the row as one CSV line.
    pub fn write_csv(&self, out: &mut impl Write) -> std::io::Result<()> {
        let tool = match self.tool {
            Some(ToolMode::Needle) => "needle",
            Some(ToolMode::Palpate) => "finger",
            None => "",
        };
        write!(
            out,
            "{:.6},{tool},{:.4},{:.5},{:.5},{},",
            self.time_s,
            rounded(self.depth_mm, 1e4),
            rounded(self.force_n, 1e5),
            rounded(self.rendered_force_n, 1e5),
            self.tissue.map_or("", TissueRole::name)
        )?;
        for (i, e) in self.events().enumerate() {
            if i > 0 {
                out.write_all(b";")?;
            }
            e.write_name(out)?;
        }
        out.write_all(b"\n")
    }

    /// Reads one CSV line (without its newline).
    ///
    /// # Errors
    /// When the line is not a trace row; [`TraceRowError`] says which column is wrong.
    pub fn parse_csv(line: &str) -> Result<Self, TraceRowError> {
        let fields: Vec<&str> = line.split(',').collect();
        let [time, tool, depth, force, rendered, tissue, event] = fields[..] else {
            return Err(TraceRowError::Columns(fields.len()));
        };
        let number = |column: &'static str, text: &str| -> Result<f64, TraceRowError> {
            text.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| TraceRowError::NotFinite {
                    column,
                    text: text.to_owned(),
                })
        };
        let tool = match tool {
            "needle" => Some(ToolMode::Needle),
            "finger" => Some(ToolMode::Palpate),
            "" => None,
            other => return Err(TraceRowError::Tool(other.to_owned())),
        };
        let tissue = match tissue {
            "" => None,
            name => Some(role_named(name).ok_or_else(|| TraceRowError::Tissue(name.to_owned()))?),
        };
        let mut events = [None, None];
        if !event.is_empty() {
            let names: Vec<&str> = event.split(';').collect();
            if names.len() > events.len() {
                return Err(TraceRowError::TooManyEvents(event.to_owned()));
            }
            for (slot, name) in events.iter_mut().zip(names) {
                *slot = Some(
                    TraceEvent::parse(name).ok_or_else(|| TraceRowError::Event(name.to_owned()))?,
                );
            }
        }
        Ok(Self {
            time_s: number("time_s", time)?,
            tool,
            depth_mm: number("depth_mm", depth)?,
            force_n: number("force_n", force)?,
            rendered_force_n: number("rendered_force_n", rendered)?,
            tissue,
            events,
        })
    }
}

/// `v` rounded to `1 / per_unit`, with a value that rounds to zero written as 0 (not -0).
fn rounded(v: f64, per_unit: f64) -> f64 {
    (v * per_unit).round() / per_unit + 0.0
}

/// The servo-side sender of [`TickFacts`] and the frame loop's [`Tracer`] that takes them.
pub fn trace_channel() -> (Sender<TickFacts>, Tracer) {
    let (tx, rx) = crossbeam_channel::bounded(TRACE_CHANNEL);
    (tx, Tracer::new(rx))
}

/// Whether the servo ran the force field on the tick of `state`: it does when the device's
/// read succeeded and its pose was accepted (`ServoCore::tick`); otherwise it holds the
/// field's last force and the session did not tick.
pub fn field_ran(state: &ServoState) -> bool {
    !state.safety.inputs.device_stale && state.pose_fault.is_none()
}

/// Pairs the servo's states with the session's facts, in the frame loop: one [`TraceRow`] per
/// servo tick.
///
/// The facts of a tick are sent before the servo publishes the tick's state, so they have
/// arrived when the state is read. A tick on which the field did not run ([`field_ran`]) takes
/// the previous tick's facts without their events (the servo holds the field's last force);
/// a tick whose facts were lost (the channel was full) is paired the same way and counted
/// ([`Tracer::missing_facts`]). After servo states were lost (their channel was full), the
/// facts are found again by the tool state they carry.
#[derive(Debug)]
pub struct Tracer {
    facts: Receiver<TickFacts>,
    pending: VecDeque<TickFacts>,
    last: Option<TickFacts>,
    missing: u64,
}

impl Tracer {
    /// A tracer taking facts from `facts`.
    pub fn new(facts: Receiver<TickFacts>) -> Self {
        Self {
            facts,
            pending: VecDeque::new(),
            last: None,
            missing: 0,
        }
    }

    /// The row of the servo tick `state` (states in tick order).
    pub fn row(&mut self, state: &ServoState) -> TraceRow {
        let mut events = [None, None];
        if field_ran(state) {
            self.pending.extend(self.facts.try_iter());
            match self.pending.iter().position(|f| f.tool == state.tool) {
                Some(i) => {
                    self.pending.drain(..i);
                    self.last = self.pending.pop_front();
                    events = self.last.map_or([None, None], |f| f.events);
                }
                None => self.missing += 1,
            }
        }
        let tool = state.tool;
        match self.last {
            Some(f) => TraceRow {
                time_s: state.time_s,
                tool: Some(f.mode),
                depth_mm: f.depth_mm,
                force_n: f.force_n,
                rendered_force_n: state.force_n.dot(f.against),
                tissue: f.tissue,
                events,
            },
            None => TraceRow {
                time_s: state.time_s,
                tool: None,
                depth_mm: 0.0,
                force_n: 0.0,
                rendered_force_n: -state.force_n.dot(needle_direction(tool.orientation)),
                tissue: None,
                events,
            },
        }
    }

    /// Ticks on which the field ran but whose facts never arrived.
    pub fn missing_facts(&self) -> u64 {
        self.missing
    }
}

/// Writes the trace as CSV: the header, then one line per row.
#[derive(Debug)]
pub struct TraceWriter<W: Write> {
    out: W,
    rows: u64,
}

impl<W: Write> TraceWriter<W> {
    /// A writer that has written the header to `out`.
    pub fn new(mut out: W) -> std::io::Result<Self> {
        writeln!(out, "{TRACE_HEADER}")?;
        Ok(Self { out, rows: 0 })
    }

    /// Writes one row.
    pub fn write(&mut self, row: &TraceRow) -> std::io::Result<()> {
        row.write_csv(&mut self.out)?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flushes and returns the output.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// A trace file being written.
#[derive(Debug)]
pub struct TraceFile {
    path: PathBuf,
    writer: TraceWriter<BufWriter<std::fs::File>>,
}

impl TraceFile {
    /// Creates (or truncates) `path` and writes the header.
    pub fn create(path: &Path) -> Result<Self, SimError> {
        let fail = |e: std::io::Error| trace_error(path, e);
        let file = std::fs::File::create(path).map_err(fail)?;
        Ok(Self {
            path: path.to_path_buf(),
            writer: TraceWriter::new(BufWriter::new(file)).map_err(fail)?,
        })
    }

    /// Writes one row.
    pub fn write(&mut self, row: &TraceRow) -> Result<(), SimError> {
        self.writer
            .write(row)
            .map_err(|e| trace_error(&self.path, e))
    }

    /// Flushes the file; returns its path and the rows written.
    pub fn finish(self) -> Result<(PathBuf, u64), SimError> {
        let rows = self.writer.rows();
        let path = self.path;
        self.writer
            .finish()
            .and_then(|w| w.into_inner().map_err(std::io::IntoInnerError::into_error))
            .and_then(|f| f.sync_all())
            .map_err(|e| trace_error(&path, e))?;
        Ok((path, rows))
    }
}

fn trace_error(path: &Path, source: std::io::Error) -> SimError {
    SimError::File {
        what: "cannot write the trace",
        path: path.to_path_buf(),
        source,
    }
}

/// Reads a trace file: the exact header, then rows. Errors name the file and the line.
pub fn read_trace(path: &Path) -> Result<Vec<TraceRow>, SimError> {
    let shown = path.display();
    let unread = |source| SimError::File {
        what: "cannot read the trace",
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(unread)?;
    let mut rows = Vec::new();
    for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.map_err(unread)?;
        if i == 0 {
            if line != TRACE_HEADER {
                return Err(SimError::BadFile(format!(
                    "{shown} is not a clem trace: its first line is not '{TRACE_HEADER}'"
                )));
            }
            continue;
        }
        let row = TraceRow::parse_csv(&line).map_err(|source| SimError::TraceLine {
            path: path.to_path_buf(),
            line: i + 1,
            source,
        })?;
        rows.push(row);
    }
    if rows.is_empty() && std::fs::metadata(path).is_ok_and(|m| m.len() == 0) {
        return Err(SimError::BadFile(format!(
            "{shown} is empty, not a clem trace"
        )));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use clem_haptics::HapticDevice as _;

    fn row(events: [Option<TraceEvent>; 2]) -> TraceRow {
        TraceRow {
            time_s: 1.234,
            tool: Some(ToolMode::Needle),
            depth_mm: 12.34567,
            force_n: 0.5,
            rendered_force_n: -0.25,
            tissue: Some(TissueRole::Vein),
            events,
        }
    }

    #[test]
    fn a_row_is_one_csv_line_that_reads_back() {
        let r = row([
            Some(TraceEvent::Puncture(TissueRole::Vein)),
            Some(TraceEvent::Flashback),
        ]);
        let mut text = Vec::new();
        r.write_csv(&mut text).unwrap();
        let text = String::from_utf8(text).unwrap();
        assert_eq!(
            text,
            "1.234000,needle,12.3457,0.50000,-0.25000,vein,puncture:vein;flashback\n"
        );
        let back = TraceRow::parse_csv(text.trim_end()).unwrap();
        assert_eq!(back.events, r.events);
        assert_eq!(back.tissue, r.tissue);
        assert_eq!(back.tool, r.tool);
        // Every number in its own column, at the precision written.
        assert!((back.time_s - 1.234).abs() < 1e-12);
        assert!((back.depth_mm - 12.3457).abs() < 1e-12);
        assert_eq!((back.force_n, back.rendered_force_n), (0.5, -0.25));
        assert!(back.is_puncture());
        let empty = TraceRow::parse_csv("0.001000,,0.0000,0.00000,0.00000,,").unwrap();
        assert_eq!(empty.tool, None);
        assert!(!empty.is_puncture() && empty.events().next().is_none());
        assert_eq!(
            TraceRow::parse_csv("0.001,needle,0,0,0,"),
            Err(TraceRowError::Columns(6))
        );
        assert_eq!(
            TraceRow::parse_csv("0.001,needle,0,0,NaN,,"),
            Err(TraceRowError::NotFinite {
                column: "rendered_force_n",
                text: "NaN".to_owned()
            })
        );
        for bad in [
            "0.001,needle,0,0,0,",
            "0.001,knife,0,0,0,,,",
            "0.001,needle,x,0,0,,",
            "0.001,needle,0,0,NaN,,",
            "0.001,needle,0,0,0,bark,",
            "0.001,needle,0,0,0,,puncture:bark",
            "0.001,needle,0,0,0,,flashback;withdrawn;skin_contact",
        ] {
            assert!(TraceRow::parse_csv(bad).is_err(), "{bad}");
        }
    }

    /// A device that moves 0.01 mm a tick along x, fails its read on ticks 5–7 and reports an
    /// impossible pose (outside the workspace) on tick 12.
    struct Faulty {
        k: u64,
    }

    impl clem_haptics::HapticDevice for Faulty {
        fn read_state(&mut self) -> Result<ToolState, clem_haptics::DeviceError> {
            let k = self.k;
            self.k += 1;
            if (5..8).contains(&k) {
                return Err(clem_haptics::DeviceError::Lost("unplugged"));
            }
            let x = if k == 12 { 1e4 } else { 0.01 * k as f64 };
            Ok(ToolState {
                position_mm: DVec3::new(x, 0.0, 0.0),
                timestamp_s: k as f64 * 1e-3,
                ..ToolState::default()
            })
        }
        fn command_force(&mut self, _force_n: DVec3) -> Result<(), clem_haptics::DeviceError> {
            Ok(())
        }
        fn capabilities(&self) -> clem_haptics::Capabilities {
            clem_haptics::Capabilities::geomagic_touch()
        }
    }

    #[test]
    fn the_tracer_pairs_each_servo_tick_with_the_facts_of_the_field_call_it_made() {
        let (tx, mut tracer) = trace_channel();
        // A field whose facts say which call it was (the depth) and push 0.5 N against +x.
        let mut calls = 0u64;
        let mut field = move |tool: &ToolState, _dt: f64| {
            calls += 1;
            let facts = TickFacts {
                tool: *tool,
                mode: ToolMode::Needle,
                depth_mm: calls as f64,
                against: DVec3::NEG_X,
                force_n: 0.5,
                tissue: None,
                events: [(calls == 3).then_some(TraceEvent::SkinContact), None],
            };
            tx.try_send(facts).unwrap();
            DVec3::new(-0.5, 0.0, 0.0)
        };
        let mut device = Faulty { k: 0 };
        let mut core = clem_haptics::ServoCore::new(
            &clem_haptics::ServoConfig::default(),
            &device.capabilities(),
        );
        let mut rows = Vec::new();
        let mut ran = 0u64;
        for k in 0..20 {
            let state = core.tick(&mut device, &mut field, k as f64 * 1e-3, false);
            ran += u64::from(field_ran(&state));
            let row = tracer.row(&state);
            // The facts paired are those of the field's latest call.
            assert_eq!(row.depth_mm, ran as f64, "tick {k}");
            assert_eq!(row.time_s, state.time_s);
            assert_eq!(row.rendered_force_n, -state.force_n.x);
            rows.push(row);
        }
        // Ticks 5–7 (no pose) and 12 (refused) ran no field: 16 calls.
        assert_eq!(ran, 16);
        assert_eq!(tracer.missing_facts(), 0);
        let marked: Vec<usize> = rows
            .iter()
            .enumerate()
            .filter(|(_, r)| r.events().next().is_some())
            .map(|(i, _)| i)
            .collect();
        assert_eq!(marked, [2], "the event is on its own tick only");
        assert_eq!(
            rows[6].depth_mm, 5.0,
            "a tick without a pose repeats the last facts"
        );
    }

    #[test]
    fn every_needle_event_has_its_trace_names() {
        use NeedleEvent as N;
        let name = |e: &N| {
            TraceEvent::of(e)
                .iter()
                .flatten()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(";")
        };
        let entered = |role| N::Entered {
            role,
            depth_mm: 1.0,
            force_n: 1.0,
        };
        assert_eq!(
            name(&N::SkinContact {
                point_mm: DVec3::ZERO
            }),
            "skin_contact"
        );
        assert_eq!(
            name(&N::SkinPuncture {
                entry_mm: DVec3::ZERO,
                axis: DVec3::Z,
                normal: DVec3::Z,
                force_n: 2.0
            }),
            "puncture:skin"
        );
        assert_eq!(name(&entered(TissueRole::Vein)), "puncture:vein;flashback");
        assert_eq!(
            name(&entered(TissueRole::Artery)),
            "puncture:artery;arterial_puncture"
        );
        assert_eq!(
            name(&entered(TissueRole::Lung)),
            "puncture:lung;pneumothorax"
        );
        assert_eq!(name(&entered(TissueRole::Muscle)), "puncture:muscle");
        assert_eq!(name(&N::BoneContact { depth_mm: 3.0 }), "bone_contact");
        assert_eq!(name(&N::Withdrawn), "withdrawn");
        for text in [
            "skin_contact",
            "puncture:skin",
            "bone_contact",
            "flashback",
            "arterial_puncture",
            "pneumothorax",
            "withdrawn",
        ] {
            assert_eq!(TraceEvent::parse(text).unwrap().to_string(), text);
        }
    }
}
