//! From a CT (and optional label masks) or from the phantom to a [`Scene`].

use crate::phantom::{
    LABEL_ARTERY, LABEL_CLAVICLE, LABEL_FAT, LABEL_FIRST_RIB, LABEL_LUNG, LABEL_MUSCLE, LABEL_SKIN,
    LABEL_VEIN, Phantom,
};
use crate::segment::{
    SurfaceOptions, bone_mask, deepest_point, extreme_point, lung_mask, mask_surface, open_largest,
    resample_nearest, voxels_in,
};
use crate::{AnatomyError, body_mask};
use clem_geom::{DVec3, Volume};
use clem_scene::landmark;
use clem_scene::{Scene, Tissue, TissueRole};

/// Thresholds and sizes for building a scene from a CT.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneOptions {
    /// The skin: the body is everything above this, HU (−300 separates tissue from air).
    pub skin_hu: f64,
    /// Bone candidates are at or above this, HU.
    pub bone_hu: f64,
    /// A bone component must contain cortex at or above this, HU.
    pub bone_seed_hu: f64,
    /// Lung is air below this inside the body, HU.
    pub lung_hu: f64,
    /// Bone and lung components smaller than this are dropped, mm³.
    pub min_component_mm3: f64,
    /// The body is opened with this radius to detach the table, mm (0: off).
    pub opening_mm: f64,
    /// Surface smoothing and decimation for every tissue.
    pub surface: SurfaceOptions,
    /// Landmarks the caller knows (e.g. the insertion site, `NAME`, mm): placed as given and
    /// never replaced by one the data defines; the clavicle point is found from them.
    pub landmarks: Vec<(String, DVec3)>,
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self {
            skin_hu: -300.0,
            bone_hu: 200.0,
            bone_seed_hu: 600.0,
            lung_hu: -400.0,
            min_component_mm3: 1000.0,
            opening_mm: 3.0,
            surface: SurfaceOptions {
                smooth_iterations: 10,
                target_triangles: Some(400_000),
            },
            landmarks: Vec::new(),
        }
    }
}

/// A label mask or multi-label map on its own grid (e.g. a TotalSegmentator NIfTI output).
#[derive(Debug, Clone)]
pub struct LabelMap {
    /// The structure name (a mask's file stem, e.g. `subclavian_artery_left`).
    pub name: String,
    /// The role of its tissues; `None` to guess it from `name`.
    pub role: Option<TissueRole>,
    /// The values: 0 outside; one structure per distinct positive integer.
    pub values: Volume<f32>,
    /// Names of the values (e.g. from an ITK-SNAP label file or a 3D Slicer colour table);
    /// a value without one is called `NAME_VALUE`.
    pub names: std::collections::BTreeMap<i64, String>,
}

/// What building a scene found, for the summary a user reads.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneReport {
    /// Bone components kept.
    pub bone_components: usize,
    /// Lung components kept.
    pub lung_components: usize,
    /// Notes (e.g. a landmark that could not be placed).
    pub notes: Vec<String>,
}

/// Builds a scene from a CT: the skin (the body's outer surface, table detached, cavities
/// filled), bone (hysteresis threshold; vessel label masks excluded), lung (air inside the
/// body), and one tissue per structure in `labels`. The caller's landmarks
/// ([`SceneOptions::landmarks`]) are placed first; landmarks that the data defines are added
/// where the caller gave none: `vein_target` and `artery_target` at the deepest point of the
/// first vein and artery masks, `pleura_target` at the lung apex, and `clavicle_point` over a
/// clavicle-like bone near the caller's `insertion_site` (see [`clavicle_point_from_bone`];
/// without an insertion site, or with no such bone, a note says to give it). The insertion
/// site and the sternal notch need the caller. `progress` hears each step.
pub fn scene_from_ct(
    name: &str,
    ct: &Volume<f32>,
    labels: &[LabelMap],
    options: &SceneOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<(Scene, SceneReport), AnatomyError> {
    let mut built = Built {
        scene: Scene {
            name: name.to_owned(),
            landmarks: options.landmarks.clone(),
            ..Scene::default()
        },
        report: SceneReport::default(),
    };
    progress("body mask");
    let body = ct_body(ct, options, progress);
    progress("skin surface");
    built.scene.tissues.push(Tissue::new(
        "skin",
        TissueRole::Skin,
        mask_surface(&body, &options.surface)?,
    ));
    let structures = label_structures(labels)?;
    progress("bone (hysteresis threshold)");
    let min_voxels = voxels_in(&body, options.min_component_mm3);
    let (bone, bones) = bone_mask(
        ct,
        &body,
        options.bone_hu,
        options.bone_seed_hu,
        min_voxels,
        Some(&vessels_on(&body, &structures)),
    );
    built.add_bone(&bone, bones, &body, options)?;
    progress("lung (air inside the body)");
    let (lung, lungs) = lung_mask(ct, &body, options.lung_hu, min_voxels);
    built.add_lung(&lung, lungs, options)?;
    for structure in &structures {
        progress(&format!("{} ({})", structure.name, structure.role.name()));
        built.add_structure(structure, &options.surface)?;
    }
    Ok((built.scene, built.report))
}

/// The body of a CT as [`SceneOptions`] define it: above [`SceneOptions::skin_hu`], opened
/// by [`SceneOptions::opening_mm`] to detach the table (`progress` hears when it is).
pub(crate) fn ct_body(
    ct: &Volume<f32>,
    options: &SceneOptions,
    progress: &mut dyn FnMut(&str),
) -> Volume<bool> {
    let body = body_mask(ct, options.skin_hu);
    let min_spacing = ct.spacing_mm().into_iter().fold(f64::INFINITY, f64::min);
    let radius = (options.opening_mm / min_spacing).round() as usize;
    if radius == 0 {
        return body;
    }
    progress("detaching the table");
    open_largest(&body, radius)
}

/// One structure of the caller's label maps: its name, role and mask (on its map's grid).
struct Structure {
    name: String,
    role: TissueRole,
    mask: Volume<bool>,
}

/// The structures of `labels`, one per distinct value of each map; refuses a structure whose
/// role is neither given nor told by its name.
fn label_structures(labels: &[LabelMap]) -> Result<Vec<Structure>, AnatomyError> {
    let mut structures = Vec::new();
    for map in labels {
        for (value, name) in label_values(map) {
            let role = map
                .role
                .or_else(|| TissueRole::from_structure_name(&name))
                .ok_or_else(|| {
                    AnatomyError::BadOption(format!(
                        "cannot tell the role of '{name}' from its name: give it as FILE:ROLE \
                         (skin, fat, muscle, bone, vein, artery, lung)"
                    ))
                })?;
            let mut mask = map.values.filled_like(false);
            for (m, &v) in mask.data_mut().iter_mut().zip(map.values.data()) {
                *m = (f64::from(v) - value).abs() < 0.5;
            }
            structures.push(Structure { name, role, mask });
        }
    }
    Ok(structures)
}

/// The vein and artery structures resampled onto the grid of `body`: what the bone mask
/// leaves out.
fn vessels_on(body: &Volume<bool>, structures: &[Structure]) -> Volume<bool> {
    let mut all = body.filled_like(false);
    for s in structures {
        if matches!(s.role, TissueRole::Vein | TissueRole::Artery) {
            let on_ct = resample_nearest(&s.mask, &all);
            for (a, &m) in all.data_mut().iter_mut().zip(on_ct.data()) {
                *a = *a || m;
            }
        }
    }
    all
}

/// The scene being built from a CT and what the report says of it.
struct Built {
    scene: Scene,
    report: SceneReport,
}

impl Built {
    /// The bone tissue (when `components` > 0), and the clavicle point over it near the
    /// insertion site where the caller gave none; a note for what is missing.
    fn add_bone(
        &mut self,
        bone: &Volume<bool>,
        components: usize,
        body: &Volume<bool>,
        options: &SceneOptions,
    ) -> Result<(), AnatomyError> {
        self.report.bone_components = components;
        if components == 0 {
            self.report.notes.push(format!(
                "no bone: no component at or above {} HU with cortex at {} HU",
                options.bone_hu, options.bone_seed_hu
            ));
            return Ok(());
        }
        self.scene.tissues.push(Tissue::new(
            "bone",
            TissueRole::Bone,
            mask_surface(bone, &options.surface)?,
        ));
        if self.scene.landmark(landmark::CLAVICLE_POINT).is_some() {
            return Ok(());
        }
        match self.scene.landmark(landmark::INSERTION_SITE) {
            Some(insertion) => match clavicle_point_from_bone(bone, body, insertion) {
                Some(p) => self.scene.set_landmark(landmark::CLAVICLE_POINT, p),
                None => self.report.notes.push(format!(
                    "clavicle_point: no clavicle-like bone within {CLAVICLE_SEARCH_MM} mm \
                     above the insertion site (give it with --landmark)"
                )),
            },
            None => self.report.notes.push(
                "clavicle_point: found from the bone only with an insertion_site \
                 (give either with --landmark)"
                    .to_owned(),
            ),
        }
        Ok(())
    }

    /// The lung tissue (when `components` > 0), and the pleura target at its apex where the
    /// caller gave none; a note when there is no lung.
    fn add_lung(
        &mut self,
        lung: &Volume<bool>,
        components: usize,
        options: &SceneOptions,
    ) -> Result<(), AnatomyError> {
        self.report.lung_components = components;
        if components == 0 {
            self.report.notes.push(format!(
                "no lung: no air below {} HU inside the body",
                options.lung_hu
            ));
            return Ok(());
        }
        self.scene.tissues.push(Tissue::new(
            "lung",
            TissueRole::Lung,
            mask_surface(lung, &options.surface)?,
        ));
        if self.scene.landmark(landmark::PLEURA_TARGET).is_none()
            && let Some(apex) = extreme_point(lung, DVec3::Z)
        {
            self.scene.set_landmark(landmark::PLEURA_TARGET, apex);
        }
        Ok(())
    }

    /// A label structure's tissue, and the vein or artery target at its deepest point where
    /// the caller gave none; an empty or too thin mask is left out with a note.
    fn add_structure(
        &mut self,
        structure: &Structure,
        surface: &SurfaceOptions,
    ) -> Result<(), AnatomyError> {
        let Structure { name, role, mask } = structure;
        let mesh = match mask_surface(mask, surface) {
            Ok(mesh) => mesh,
            Err(AnatomyError::BadOption(_)) if !mask.data().iter().any(|&b| b) => {
                self.report.notes.push(format!("{name}: the mask is empty"));
                return Ok(());
            }
            Err(AnatomyError::LevelOutsideData { .. }) => {
                // Smoothing the mask left no voxel at half: a shell a voxel thin.
                self.report.notes.push(format!(
                    "{name}: too thin to mesh at this voxel size (left out)"
                ));
                return Ok(());
            }
            Err(e) => return Err(e),
        };
        let target = match role {
            TissueRole::Vein => Some(landmark::VEIN_TARGET),
            TissueRole::Artery => Some(landmark::ARTERY_TARGET),
            _ => None,
        };
        if let Some(target) = target
            && self.scene.landmark(target).is_none()
            && let Some(p) = deepest_point(mask)
        {
            self.scene.set_landmark(target, p);
        }
        self.scene
            .tissues
            .push(Tissue::new(name.clone(), *role, mesh));
        Ok(())
    }
}

/// How far from the insertion site the clavicle is looked for, mm (the infraclavicular
/// insertion site lies 1–2 cm below the clavicle's lower edge, and the bone is 1–2 cm thick).
pub const CLAVICLE_SEARCH_MM: f64 = 50.0;

/// The skin point over a clavicle-like bone nearest `insertion` (mm): the bone voxel nearest
/// the insertion site among those above it (higher z) within [`CLAVICLE_SEARCH_MM`]; the
/// bone's cross-section in the sagittal slab through that voxel (±2 mm in x, within 12 mm of
/// it); and the body's surface voxel nearest that section's centre. The bone is clavicle-like
/// when the section is a rod's (at most 25 mm across — an adult clavicle is about 1–2 cm thick,
/// Gray's Anatomy), the bone continues 10 mm medially and laterally (it runs across the body),
/// and its centre lies within 30 mm of the skin (the clavicle is subcutaneous). `None` when no
/// bone passes these tests.
pub fn clavicle_point_from_bone(
    bone: &Volume<bool>,
    body: &Volume<bool>,
    insertion: DVec3,
) -> Option<DVec3> {
    let points = |mask: &Volume<bool>, keep: &dyn Fn(DVec3) -> bool| -> Vec<DVec3> {
        let [nx, ny, _] = mask.dims();
        mask.data()
            .iter()
            .enumerate()
            .filter(|(_, m)| **m)
            .map(|(n, _)| {
                mask.index_to_world(
                    (n % nx) as f64,
                    ((n / nx) % ny) as f64,
                    (n / (nx * ny)) as f64,
                )
            })
            .filter(|p| keep(*p))
            .collect()
    };
    let near = points(bone, &|p| {
        p.z > insertion.z && p.distance(insertion) <= CLAVICLE_SEARCH_MM
    });
    let seed = near
        .iter()
        .copied()
        .min_by(|a, b| a.distance(insertion).total_cmp(&b.distance(insertion)))?;
    let in_section = |p: &DVec3, x: f64| {
        (p.x - x).abs() <= 2.0 && DVec3::new(0.0, p.y - seed.y, p.z - seed.z).length() <= 12.0
    };
    let section: Vec<DVec3> = near
        .iter()
        .copied()
        .filter(|p| in_section(p, seed.x))
        .collect();
    let centre = section.iter().copied().sum::<DVec3>() / section.len().max(1) as f64;
    let across = section
        .iter()
        .map(|p| DVec3::new(0.0, p.y - centre.y, p.z - centre.z).length())
        .fold(0.0, f64::max);
    let continues = [-10.0, 10.0].into_iter().all(|dx| {
        let x = seed.x + dx;
        !points(bone, &|p| in_section(&p, x)).is_empty()
    });
    if 2.0 * across > 25.0 || !continues {
        return None;
    }
    // The body's surface voxels: inside, with an outside 6-neighbour.
    let [nx, ny, nz] = body.dims();
    let data = body.data();
    let surface = points(body, &|p| p.distance(centre) <= 30.0)
        .into_iter()
        .filter(|p| {
            let g = body.world_to_index(*p).round();
            let (i, j, k) = (g.x as usize, g.y as usize, g.z as usize);
            let outside = |i: usize, j: usize, k: usize| {
                i >= nx || j >= ny || k >= nz || !data[i + nx * (j + ny * k)]
            };
            i == 0
                || j == 0
                || k == 0
                || outside(i + 1, j, k)
                || outside(i - 1, j, k)
                || outside(i, j + 1, k)
                || outside(i, j - 1, k)
                || outside(i, j, k + 1)
                || outside(i, j, k - 1)
        });
    surface.min_by(|a, b| a.distance(centre).total_cmp(&b.distance(centre)))
}

/// The distinct positive integer values of a label map with a name for each: the table's
/// name where [`LabelMap::names`] has one, else the map's name for a binary mask and
/// `NAME_VALUE` for a multi-label map.
fn label_values(map: &LabelMap) -> Vec<(f64, String)> {
    let mut values: Vec<i64> = map
        .values
        .data()
        .iter()
        .filter(|v| v.is_finite() && **v >= 0.5)
        .map(|v| v.round() as i64)
        .collect();
    values.sort_unstable();
    values.dedup();
    let single = values.len() == 1;
    values
        .into_iter()
        .map(|v| {
            let name = match map.names.get(&v) {
                Some(n) => n.clone(),
                None if single => map.name.clone(),
                None => format!("{}_{v}", map.name),
            };
            (v as f64, name)
        })
        .collect()
}

/// A surface from an analytic distance (mm, positive inside): its zero level (smooth, no
/// voxel terraces), lightly smoothed and decimated as `surface` says.
fn distance_surface(
    distance: &Volume<f32>,
    surface: &SurfaceOptions,
) -> Result<clem_geom::TriMesh, AnatomyError> {
    let mut mesh = crate::marching_cubes(distance, 0.0)?;
    if surface.smooth_iterations > 0 {
        mesh = crate::taubin_smooth(&mesh, 2, crate::TAUBIN_LAMBDA, crate::TAUBIN_MU)?;
    }
    match surface.target_triangles {
        Some(t) => crate::decimate(&mesh, t),
        None => Ok(mesh),
    }
}

/// The phantom's scene, from its ground-truth labels: the skin (the body's outer surface),
/// fat, muscle, the clavicle and the first rib, the subclavian vein and artery, and the lung
/// (with its pleural layer), with the phantom's landmarks.
pub fn phantom_scene(phantom: &Phantom, surface: &SurfaceOptions) -> Result<Scene, AnatomyError> {
    let labels = &phantom.labels;
    // The tissues under the skin stop one voxel inside the map's outer layer, so where the
    // modelled region is cut their cut faces lie a voxel behind the skin's instead of in its
    // plane (coplanar faces z-fight in the view).
    let [nx, ny, nz] = labels.dims();
    let inner = |n: usize| {
        let (i, j, k) = (n % nx, (n / nx) % ny, n / (nx * ny));
        let inside = |v: usize, len: usize| v >= 2 && v + 2 < len;
        inside(i, nx) && inside(j, ny) && inside(k, nz)
    };
    labelled_scene(
        "phantom",
        &phantom.body_distance(),
        &phantom.landmarks,
        "first_rib",
        surface,
        &|label| {
            let mut mask = labels.filled_like(false);
            for (n, (o, &l)) in mask.data_mut().iter_mut().zip(labels.data()).enumerate() {
                *o = l == label && inner(n);
            }
            mask_surface(&mask, surface)
        },
    )
}

/// A generated patient's scene on a grid of `voxel_mm`: the skin from its body distance and
/// every tissue under it from its region's distance ([`crate::patient::Patient::region_volumes`]), so no
/// surface has voxel terraces, with the patient's landmarks. The ribs (all labelled as bone
/// with the first rib's label) are one tissue, `ribs`.
pub fn patient_scene(
    patient: &crate::patient::Patient,
    voxel_mm: f64,
    surface: &SurfaceOptions,
) -> Result<Scene, AnatomyError> {
    let regions = patient.region_volumes(voxel_mm)?;
    labelled_scene(
        &patient.name(),
        &patient.body_distance_volume(voxel_mm)?,
        &patient.landmarks,
        "ribs",
        surface,
        &|label| {
            let n = crate::patient::REGIONS
                .iter()
                .position(|&l| l == label)
                .ok_or_else(|| AnatomyError::BadOption(format!("no region for label {label}")))?;
            distance_surface(&regions[n], surface)
        },
    )
}

/// A scene of the phantom's tissues (its `LABEL_*` values): the skin from an analytic body
/// distance, each tissue under it from `region(label)`; the first-rib label's tissue is
/// called `rib_name`.
fn labelled_scene(
    name: &str,
    body_distance: &Volume<f32>,
    landmarks: &[(String, DVec3)],
    rib_name: &str,
    surface: &SurfaceOptions,
    region: &(dyn Fn(u8) -> Result<clem_geom::TriMesh, AnatomyError> + Sync),
) -> Result<Scene, AnatomyError> {
    let parts = [
        ("skin", TissueRole::Skin, LABEL_SKIN),
        ("subcutaneous_fat", TissueRole::Fat, LABEL_FAT),
        ("pectoralis_major", TissueRole::Muscle, LABEL_MUSCLE),
        ("clavicle", TissueRole::Bone, LABEL_CLAVICLE),
        (rib_name, TissueRole::Bone, LABEL_FIRST_RIB),
        ("subclavian_vein", TissueRole::Vein, LABEL_VEIN),
        ("subclavian_artery", TissueRole::Artery, LABEL_ARTERY),
        ("lung", TissueRole::Lung, LABEL_LUNG),
    ];
    let tissues = parts
        .iter()
        .map(|&(name, role, label)| {
            let mesh = if role == TissueRole::Skin {
                distance_surface(body_distance, surface)?
            } else {
                region(label)?
            };
            Ok(Tissue::new(name, role, mesh))
        })
        .collect::<Result<Vec<_>, AnatomyError>>()?;
    Ok(Scene {
        name: name.to_owned(),
        tissues,
        landmarks: landmarks.to_vec(),
    })
}
