use crate::session::{SkinMechanics, Snapshot, ToolMode};
use clem_geom::{DVec3, GeomError, TriMesh};
use clem_model::{AnyProfile, Deformer};

/// The deformed skin, updated from the servo's latest [`Snapshot`] once per frame.
///
/// The skin as drawn: the C-LEM Deformer applied to the skin mesh with the same contact the
/// servo renders the force of, so what is seen is what is felt.
#[derive(Debug)]
pub struct SkinView {
    deformer: Deformer<AnyProfile>,
    mechanics: SkinMechanics,
    mode: ToolMode,
    /// The contact the skin is deformed for (`None`: at rest).
    contact: Option<(DVec3, DVec3)>,
}

impl SkinView {
    /// Indexes the skin's rest shape (the mesh's own positions, shared).
    pub fn new(skin: &TriMesh, mechanics: SkinMechanics) -> Result<Self, GeomError> {
        Ok(Self {
            deformer: Deformer::new(
                std::sync::Arc::clone(skin.shared_positions()),
                mechanics.needle.profile,
            )?,
            mechanics,
            mode: ToolMode::Needle,
            contact: None,
        })
    }

    /// Deforms for the snapshot's contact (or releases); returns the vertices whose positions
    /// changed, each once (none when the contact is the one already drawn).
    pub fn update(&mut self, snapshot: &Snapshot) -> Result<&[u32], GeomError> {
        if snapshot.dent_mode != self.mode {
            self.mode = snapshot.dent_mode;
            let profile = match self.mode {
                ToolMode::Needle => self.mechanics.needle.profile,
                ToolMode::Palpate => self.mechanics.finger.profile,
            };
            // The old dent is released by the next deformation (the contact is forgotten).
            self.deformer.set_profile(profile)?;
            self.contact = Some((DVec3::NAN, DVec3::NAN));
        }
        if snapshot.skin_contact == self.contact {
            return Ok(&[]);
        }
        self.contact = snapshot.skin_contact;
        Ok(match snapshot.skin_contact {
            Some((rest, tip)) => self.deformer.apply(rest, tip),
            None => self.deformer.release(),
        })
    }

    /// Puts the skin back at rest; returns the vertices that moved.
    pub fn release(&mut self) -> &[u32] {
        self.contact = None;
        self.deformer.release()
    }

    /// The current skin positions, mm.
    pub fn positions(&self) -> &[DVec3] {
        self.deformer.positions()
    }
}
