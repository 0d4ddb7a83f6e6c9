//! The scene's tissues as ray-castable meshes, and the layers a needle axis passes through.

use crate::SimError;
use crate::tissue::{NeedleModel, priority};
use clem_geom::{DVec3, RayCaster, RayHit, TriMesh};
use clem_scene::{Scene, TissueRole};

/// Margin before the entry point where the layer walk starts, mm (outside the skin).
const START_BACK_MM: f64 = 1.0;

/// The deepest a needle reaches, mm: layers are found this far along the axis.
pub const MAX_DEPTH_MM: f64 = 200.0;

/// One tissue mesh with its ray caster.
#[derive(Debug)]
struct IndexedTissue {
    role: TissueRole,
    caster: RayCaster,
}

/// Every tissue of a scene, ready for ray casts: the skin first.
#[derive(Debug)]
pub struct TissueIndex {
    tissues: Vec<IndexedTissue>,
    skin_mesh: TriMesh,
    bones: Vec<usize>,
}

impl TissueIndex {
    /// Indexes the scene's tissues. The scene needs a skin.
    pub fn new(scene: &Scene) -> Result<Self, SimError> {
        let skin = scene.skin()?;
        let mut tissues = vec![IndexedTissue {
            role: TissueRole::Skin,
            caster: RayCaster::new(&skin.mesh)?,
        }];
        for t in &scene.tissues {
            if std::ptr::eq(t, skin) {
                continue;
            }
            tissues.push(IndexedTissue {
                role: t.role,
                caster: RayCaster::new(&t.mesh)?,
            });
        }
        let bones = (0..tissues.len())
            .filter(|&i| tissues[i].role == TissueRole::Bone)
            .collect();
        Ok(Self {
            tissues,
            skin_mesh: skin.mesh.clone(),
            bones,
        })
    }

    /// The skin's ray caster.
    pub fn skin(&self) -> &RayCaster {
        &self.tissues[0].caster
    }

    /// The skin mesh (rest shape).
    pub fn skin_mesh(&self) -> &TriMesh {
        &self.skin_mesh
    }

    /// The distance from `point` to the nearest surface of a tissue of `role`, mm, if one lies
    /// within `max_mm`.
    pub fn nearest_distance_mm(&self, role: TissueRole, point: DVec3, max_mm: f64) -> Option<f64> {
        self.tissues
            .iter()
            .filter(|t| t.role == role)
            .filter_map(|t| t.caster.nearest_point(point, max_mm))
            .map(|p| p.distance_mm)
            .reduce(f64::min)
    }

    /// The distance from `point` along `direction` to the nearest bone, mm, if any bone is hit
    /// within `max_mm`.
    pub fn bone_distance_mm(&self, point: DVec3, direction: DVec3, max_mm: f64) -> Option<f64> {
        self.bones
            .iter()
            .filter_map(|&i| self.tissues[i].caster.cast(point, direction, max_mm))
            .map(|h| h.t_mm)
            .reduce(f64::min)
    }

    /// Finds the layers along the axis from `entry_mm` (on the skin) along the unit
    /// `direction`, down to [`MAX_DEPTH_MM`], into `out` (its buffers are reused: no
    /// allocation once they have grown).
    pub fn layers_along(&self, entry_mm: DVec3, direction: DVec3, out: &mut Layers) {
        out.items.clear();
        let start = entry_mm - direction * START_BACK_MM;
        let reach = MAX_DEPTH_MM + START_BACK_MM;
        for (index, tissue) in self.tissues.iter().enumerate() {
            // Inside at the start? Parity of the crossings on the ray backwards.
            tissue
                .caster
                .crossings(start, -direction, 1e6, &mut out.scratch);
            let mut inside_since = (out.scratch.len() % 2 == 1).then_some(0.0);
            tissue
                .caster
                .crossings(start, direction, reach, &mut out.scratch);
            for hit in &out.scratch {
                let s = hit.t_mm - START_BACK_MM;
                match inside_since.take() {
                    Some(from) => out.items.push(Layer {
                        tissue: index,
                        role: tissue.role,
                        start_mm: from - START_BACK_MM,
                        end_mm: s,
                    }),
                    None => inside_since = Some(hit.t_mm),
                }
            }
            if let Some(from) = inside_since {
                out.items.push(Layer {
                    tissue: index,
                    role: tissue.role,
                    start_mm: from - START_BACK_MM,
                    end_mm: MAX_DEPTH_MM,
                });
            }
        }
    }

    /// The first skin crossing on the segment from `from_mm` to `to_mm`.
    pub fn skin_crossing(&self, from_mm: DVec3, to_mm: DVec3) -> Option<RayHit> {
        let d = to_mm - from_mm;
        let len = d.length();
        if len <= 0.0 {
            return None;
        }
        self.skin().cast(from_mm, d / len, len)
    }
}

/// One stretch of a needle axis inside one tissue: depths from the entry point, mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layer {
    /// Which tissue of the index (0: the skin, i.e. the whole body).
    pub tissue: usize,
    /// Its role.
    pub role: TissueRole,
    /// Depth where the axis enters it, mm.
    pub start_mm: f64,
    /// Depth where it leaves it, mm.
    pub end_mm: f64,
}

/// The layers along one axis (reusable buffers).
#[derive(Debug, Default, Clone)]
pub struct Layers {
    items: Vec<Layer>,
    scratch: Vec<RayHit>,
}

impl Layers {
    /// Empty, with room for a typical axis (no allocation in the servo tick afterwards).
    pub fn with_capacity() -> Self {
        Self {
            items: Vec::with_capacity(64),
            scratch: Vec::with_capacity(64),
        }
    }

    /// Every layer, in tissue order.
    pub fn items(&self) -> &[Layer] {
        &self.items
    }

    /// The tissue at depth `s_mm`: the highest-priority layer containing it; inside the body
    /// but in no inner tissue, skin within the skin thickness and muscle (generic soft
    /// tissue) below. `None` outside the body.
    pub fn role_at(&self, s_mm: f64, model: &NeedleModel) -> Option<TissueRole> {
        let best = self
            .items
            .iter()
            .filter(|l| l.start_mm <= s_mm && s_mm < l.end_mm)
            .max_by_key(|l| priority(l.role))?;
        if best.role == TissueRole::Skin && s_mm - best.start_mm > model.skin_thickness_mm {
            Some(TissueRole::Muscle)
        } else {
            Some(best.role)
        }
    }

    /// The first boundary deeper than `after_mm` and no deeper than `until_mm` where a layer
    /// with a membrane (`puncture_n > 0`) of a role other than the skin begins: `(depth,
    /// role)`.
    pub fn next_membrane(
        &self,
        after_mm: f64,
        until_mm: f64,
        model: &NeedleModel,
    ) -> Option<(f64, TissueRole)> {
        self.items
            .iter()
            .filter(|l| {
                l.role != TissueRole::Skin
                    && model.tissue(l.role).puncture_n > 0.0
                    && l.start_mm > after_mm
                    && l.start_mm <= until_mm
            })
            .map(|l| (l.start_mm, l.role))
            .min_by(|a, b| a.0.total_cmp(&b.0))
    }
}
