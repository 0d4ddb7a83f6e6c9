//! The trainee and records section of the side panel: the trainee field, where the records
//! go, the last recording's result (or why it failed), the trainee's learning curve (score per
//! procedure) and their last procedures, each with a Replay button.

use crate::panels::PanelAction;
use clem_records::StoredProcedure;
use eframe::egui;
use egui::{Color32, RichText};
use egui_plot::{Legend, Line, MarkerShape, Plot, Points};

/// How many of the trainee's procedures the list shows (the newest; the curve shows all).
pub const LAST_SHOWN: usize = 8;

/// What the records section shows and edits.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HistoryState {
    /// The trainee field as typed.
    pub trainee_edit: String,
    /// The trainee whose procedures are recorded and shown (empty: none recorded).
    pub trainee: String,
    /// Where the records go (as messages name it).
    pub db: String,
    /// The trainee's procedures, oldest first (as last read).
    pub procedures: Vec<StoredProcedure>,
    /// The last recording's result: the text, and whether it is a failure.
    pub message: Option<(String, bool)>,
    /// The procedure being replayed, if any.
    pub replaying: Option<i64>,
}

/// The trainee field, the records' location and message, the learning curve and the last
/// procedures with their Replay buttons.
pub fn history_section(ui: &mut egui::Ui, h: &mut HistoryState, actions: &mut Vec<PanelAction>) {
    ui.horizontal(|ui| {
        ui.label("Trainee");
        let field = ui.add(
            egui::TextEdit::singleline(&mut h.trainee_edit)
                .hint_text("name, to record procedures")
                .desired_width(180.0),
        );
        let entered = field.lost_focus() || ui.input(|i| i.key_pressed(egui::Key::Enter));
        if entered && h.trainee_edit.trim() != h.trainee {
            actions.push(PanelAction::TraineeChanged);
        }
    });
    ui.label(RichText::new(format!("records: {}", h.db)).weak());
    if let Some((text, failed)) = &h.message {
        let colour = if *failed {
            Color32::from_rgb(230, 80, 60)
        } else {
            Color32::from_rgb(110, 200, 120)
        };
        ui.colored_label(colour, text);
    }
    if h.trainee.is_empty() {
        ui.label("Enter a trainee's name to record each procedure.");
        return;
    }
    if h.procedures.is_empty() {
        ui.label(format!("No procedures of {} recorded yet.", h.trainee));
        return;
    }
    learning_curve(ui, &h.procedures);
    ui.label(RichText::new("Last procedures").strong());
    egui::Grid::new("history_last")
        .num_columns(5)
        .striped(true)
        .show(ui, |ui| {
            for (k, p) in h.procedures.iter().enumerate().rev().take(LAST_SHOWN) {
                let q = &p.procedure;
                ui.label(format!("{}.", k + 1));
                ui.label(q.started_at.get(5..16).unwrap_or(&q.started_at));
                ui.colored_label(outcome_colour(&q.outcome), q.outcome.replace('_', " "));
                ui.label(format!("{:.0}", q.score));
                let replay = ui.add_enabled(
                    p.log_bytes.is_some() && h.replaying != Some(p.id),
                    egui::Button::new("Replay"),
                );
                if replay.clicked() {
                    actions.push(PanelAction::Replay(p.id));
                }
                ui.end_row();
            }
        });
}

/// Green for a success, red for a complication, grey otherwise.
fn outcome_colour(outcome: &str) -> Color32 {
    match outcome {
        "success" => Color32::from_rgb(110, 200, 120),
        "arterial_puncture" | "pneumothorax" => Color32::from_rgb(230, 80, 60),
        _ => Color32::from_gray(170),
    }
}

/// Score (0-100) against procedure number: the line, successes green, failures red.
fn learning_curve(ui: &mut egui::Ui, procedures: &[StoredProcedure]) {
    let at = |k: usize, p: &StoredProcedure| [(k + 1) as f64, p.procedure.score];
    let line: Vec<[f64; 2]> = procedures
        .iter()
        .enumerate()
        .map(|(k, p)| at(k, p))
        .collect();
    let (ok, failed): (Vec<_>, Vec<_>) = procedures
        .iter()
        .enumerate()
        .partition(|(_, p)| !p.procedure.failed());
    let points = |v: Vec<(usize, &StoredProcedure)>| -> Vec<[f64; 2]> {
        v.into_iter().map(|(k, p)| at(k, p)).collect()
    };
    Plot::new("learning_curve")
        .height(120.0)
        .x_axis_label("procedure")
        .y_axis_label("score")
        .include_x(0.5)
        .include_x(procedures.len() as f64 + 0.5)
        .include_y(0.0)
        .include_y(100.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .legend(Legend::default())
        .show(ui, |plot| {
            plot.line(Line::new("score", line).color(Color32::from_rgb(90, 170, 255)));
            plot.points(
                Points::new("success", points(ok))
                    .radius(4.0)
                    .filled(true)
                    .color(Color32::from_rgb(110, 200, 120)),
            );
            plot.points(
                Points::new("failure", points(failed))
                    .shape(MarkerShape::Cross)
                    .radius(5.0)
                    .color(Color32::from_rgb(230, 80, 60)),
            );
        });
}
