//! The skin as drawn: the C-LEM Deformer applied to the skin mesh with the same contact the
//! servo renders the force of, so what is seen is what is felt.

use crate::session::{SkinMechanics, Snapshot, ToolMode};
use clem_geom::{DVec3, GeomError, TriMesh};
use clem_model::{AnyProfile, Deformer};

/// The deformed skin, updated from the servo's latest [`Snapshot`] once per frame.
#[derive(Debug)]
pub struct SkinView {
    deformer: Deformer<AnyProfile>,
    mechanics: SkinMechanics,
    mode: ToolMode,
}

impl SkinView {
    /// Indexes the skin's rest shape.
    pub fn new(skin: &TriMesh, mechanics: SkinMechanics) -> Result<Self, GeomError> {
        Ok(Self {
            deformer: Deformer::new(skin.positions(), mechanics.needle.profile)?,
            mechanics,
            mode: ToolMode::Needle,
        })
    }

    /// Deforms for the snapshot's contact (or releases); returns the range of vertices that
    /// changed, for the renderer's upload.
    pub fn update(
        &mut self,
        snapshot: &Snapshot,
    ) -> Result<Option<std::ops::Range<usize>>, GeomError> {
        if snapshot.dent_mode != self.mode {
            self.mode = snapshot.dent_mode;
            let profile = match self.mode {
                ToolMode::Needle => self.mechanics.needle.profile,
                ToolMode::Palpate => self.mechanics.finger.profile,
            };
            self.deformer.release();
            self.deformer.set_profile(profile)?;
        }
        match snapshot.skin_contact {
            Some((rest, tip)) => self.deformer.apply(rest, tip),
            None => self.deformer.release(),
        };
        Ok(self.deformer.changed_range())
    }

    /// The current skin positions, mm.
    pub fn positions(&self) -> &[DVec3] {
        self.deformer.positions()
    }
}
