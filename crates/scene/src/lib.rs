//! The scene the simulator loads: named tissue meshes with roles and appearance, and named
//! landmarks, all in one frame (patient LPS, mm).
//!
//! - [`Scene`], [`Tissue`] and [`TissueRole`] (with the one palette of tissue colours and
//!   opacities, [`TissueRole::default_colour`] and [`TissueRole::default_opacity`]);
//! - [`landmark`]: the landmark names the simulator and scripts rely on;
//! - [`SceneFile`] and [`TissueEntry`]: the description of a scene folder's `scene.toml`.
//!
//! This crate holds types and the pure description only: no file IO, no environment. Scene
//! folders are read and written by `clem-io` (`read_scene`, `write_scene`); scenes are built
//! from CTs, the phantom and generated patients by `clem-anatomy`.
//!
//! On disk a scene is a folder with one mesh per tissue and a `scene.toml`:
//!
//! ```toml
//! name = "phantom"
//! frame = "LPS mm"
//!
//! [[tissue]]
//! name = "skin"
//! role = "skin"            # skin | fat | muscle | bone | vein | artery | lung
//! mesh = "skin.ply"        # relative to the folder
//! colour = [0.87, 0.70, 0.60]   # linear-ish sRGB, 0..1
//! opacity = 1.0            # 0..1
//!
//! [landmarks]
//! insertion_site = [-64.7, 9.4, -33.6]   # mm, in the scene frame
//! vein_target = [-55.0, 28.0, -21.0]
//! ```
//!
//! [`SceneFile::parse`] reads the TOML text (pure, so it can be fuzzed).
//!
//! # Example
//!
//! A scene of one tissue and two landmarks, and the description a `scene.toml` holds:
//!
//! ```
//! use clem_geom::{DVec3, TriMesh};
//! use clem_scene::{Scene, SceneFile, Tissue, TissueRole, landmark};
//!
//! let skin = TriMesh::closed_box(DVec3::ZERO, DVec3::splat(100.0))?;
//! let mut scene = Scene {
//!     name: "block".to_owned(),
//!     tissues: vec![Tissue::new("skin", TissueRole::Skin, skin)],
//!     landmarks: Vec::new(),
//! };
//! scene.set_landmark(landmark::INSERTION_SITE, DVec3::new(50.0, 0.0, 50.0));
//! assert_eq!(scene.skin()?.name, "skin");
//! assert_eq!(scene.bounds(), Some((DVec3::ZERO, DVec3::splat(100.0))));
//! assert_eq!(scene.landmark("insertion_site"), Some(DVec3::new(50.0, 0.0, 50.0)));
//!
//! let file = SceneFile::parse(
//!     "name = 'block'\n[[tissue]]\nname = 'skin'\nrole = 'skin'\nmesh = 'skin.ply'\n",
//! )?;
//! assert_eq!(file.tissues[0].role, TissueRole::Skin);
//! assert!(SceneFile::parse("[[tissue]]\nrole = 'liver'\n").is_err());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use clem_geom::{DVec3, TriMesh};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why a scene or its `scene.toml` text was refused. Every message is one line.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SceneError {
    /// The `scene.toml` text is malformed (TOML, an unknown role or field, a bad frame, name,
    /// mesh path, colour, opacity or landmark); the message says how.
    #[error("{0}")]
    BadFile(String),
    /// The scene has no tissue with a role the caller needs (the simulator needs a skin).
    #[error("scene '{scene}' has no tissue with role {}", .role.name())]
    NoTissue {
        /// The scene's name.
        scene: String,
        /// The role asked for.
        role: TissueRole,
    },
}

/// What a tissue is, for rendering defaults and for the needle's tissue model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TissueRole {
    /// The outer body surface: deformed by the contact, punctured by the needle.
    Skin,
    /// Subcutaneous fat.
    Fat,
    /// Muscle (pectoralis major and deeper soft tissue).
    Muscle,
    /// Bone (clavicle, ribs): stops the needle, felt on palpation.
    Bone,
    /// A vein (the subclavian vein is the target).
    Vein,
    /// An artery (puncturing it is a complication).
    Artery,
    /// Lung and pleura (entering them is a pneumothorax).
    Lung,
}

impl TissueRole {
    /// Every role, in the order tissues are listed.
    pub const ALL: [TissueRole; 7] = [
        TissueRole::Skin,
        TissueRole::Fat,
        TissueRole::Muscle,
        TissueRole::Bone,
        TissueRole::Vein,
        TissueRole::Artery,
        TissueRole::Lung,
    ];

    /// The lowercase name used in `scene.toml`.
    pub fn name(self) -> &'static str {
        match self {
            TissueRole::Skin => "skin",
            TissueRole::Fat => "fat",
            TissueRole::Muscle => "muscle",
            TissueRole::Bone => "bone",
            TissueRole::Vein => "vein",
            TissueRole::Artery => "artery",
            TissueRole::Lung => "lung",
        }
    }

    /// The default colour (sRGB, 0..1): skin tone, yellow fat, red muscle, ivory bone, blue
    /// vein, red artery, pink lung.
    pub fn default_colour(self) -> [f32; 3] {
        match self {
            TissueRole::Skin => [0.87, 0.70, 0.60],
            TissueRole::Fat => [0.95, 0.85, 0.45],
            TissueRole::Muscle => [0.70, 0.25, 0.22],
            TissueRole::Bone => [0.93, 0.90, 0.80],
            TissueRole::Vein => [0.15, 0.30, 0.85],
            TissueRole::Artery => [0.90, 0.10, 0.10],
            TissueRole::Lung => [0.95, 0.65, 0.70],
        }
    }

    /// The default opacity: skin, bone and vessels opaque; fat and muscle faint, so that the
    /// vessels show when the skin is made transparent; lung half transparent.
    pub fn default_opacity(self) -> f32 {
        match self {
            TissueRole::Skin | TissueRole::Bone | TissueRole::Vein | TissueRole::Artery => 1.0,
            TissueRole::Fat => 0.12,
            TissueRole::Muscle => 0.25,
            TissueRole::Lung => 0.5,
        }
    }

    /// Guesses the role from a structure name such as a TotalSegmentator mask's file name
    /// (`subclavian_artery_left`, `clavicula_right`, `lung_upper_lobe_right`, `rib_right_1`).
    pub fn from_structure_name(name: &str) -> Option<TissueRole> {
        let n = name.to_ascii_lowercase();
        let has = |words: &[&str]| words.iter().any(|w| n.contains(w));
        if has(&[
            "arter",
            "aorta",
            "carotid",
            "brachiocephalic_trunk",
            "truncus",
        ]) {
            Some(TissueRole::Artery)
        } else if has(&["vein", "vena", "venous"]) {
            Some(TissueRole::Vein)
        } else if has(&[
            "rib", "clavic", "sternum", "scapula", "humerus", "vertebra", "bone", "costal",
        ]) {
            Some(TissueRole::Bone)
        } else if has(&["lung", "pleura", "lobe"]) {
            Some(TissueRole::Lung)
        } else if has(&["fat"]) {
            Some(TissueRole::Fat)
        } else if has(&["muscle", "pectoral", "scalen", "subclavius", "deltoid"]) {
            Some(TissueRole::Muscle)
        } else if has(&["skin", "body"]) {
            Some(TissueRole::Skin)
        } else {
            None
        }
    }
}

/// The landmark names the simulator and scripts rely on.
pub mod landmark {
    /// On the skin, infraclavicular: where the needle enters.
    pub const INSERTION_SITE: &str = "insertion_site";
    /// Inside the subclavian vein's lumen.
    pub const VEIN_TARGET: &str = "vein_target";
    /// Inside the subclavian artery's lumen.
    pub const ARTERY_TARGET: &str = "artery_target";
    /// On the pleura over the lung apex.
    pub const PLEURA_TARGET: &str = "pleura_target";
    /// The suprasternal (jugular) notch on the skin.
    pub const STERNAL_NOTCH: &str = "sternal_notch";
    /// On the skin over the clavicle, nearest the insertion site (over the point of the
    /// clavicle's axis nearest it): where the trainee palpates the bone before puncturing.
    pub const CLAVICLE_POINT: &str = "clavicle_point";
    /// Every standard landmark.
    pub const ALL: [&str; 6] = [
        INSERTION_SITE,
        VEIN_TARGET,
        ARTERY_TARGET,
        PLEURA_TARGET,
        STERNAL_NOTCH,
        CLAVICLE_POINT,
    ];

    /// The point called `name` in a list of named points, mm.
    pub fn find(landmarks: &[(String, clem_geom::DVec3)], name: &str) -> Option<clem_geom::DVec3> {
        landmarks.iter().find(|(n, _)| n == name).map(|(_, p)| *p)
    }
}

/// One tissue: a mesh with a name, a role and an appearance.
#[derive(Debug, Clone)]
pub struct Tissue {
    /// Unique name in the scene (also the mesh file's stem).
    pub name: String,
    /// What it is.
    pub role: TissueRole,
    /// Colour, sRGB 0..1.
    pub colour: [f32; 3],
    /// Opacity, 0..1.
    pub opacity: f32,
    /// The surface, in the scene frame (mm).
    pub mesh: TriMesh,
}

impl Tissue {
    /// A tissue with its role's default colour and opacity.
    pub fn new(name: impl Into<String>, role: TissueRole, mesh: TriMesh) -> Self {
        Self {
            name: name.into(),
            role,
            colour: role.default_colour(),
            opacity: role.default_opacity(),
            mesh,
        }
    }
}

/// Named tissue meshes and landmarks in one frame (patient LPS, mm).
#[derive(Debug, Clone, Default)]
pub struct Scene {
    /// A name for people (e.g. the CT's folder name).
    pub name: String,
    /// The tissues, skin first when there is one.
    pub tissues: Vec<Tissue>,
    /// Named points (see [`landmark`]), mm.
    pub landmarks: Vec<(String, DVec3)>,
}

impl Scene {
    /// The landmark called `name`.
    pub fn landmark(&self, name: &str) -> Option<DVec3> {
        landmark::find(&self.landmarks, name)
    }

    /// The first tissue with this role.
    pub fn tissue(&self, role: TissueRole) -> Option<&Tissue> {
        self.tissues.iter().find(|t| t.role == role)
    }

    /// The skin, or an error saying the scene has none (the simulator needs one).
    pub fn skin(&self) -> Result<&Tissue, SceneError> {
        self.tissue(TissueRole::Skin)
            .ok_or_else(|| SceneError::NoTissue {
                scene: self.name.clone(),
                role: TissueRole::Skin,
            })
    }

    /// Sets (or replaces) a landmark.
    pub fn set_landmark(&mut self, name: &str, point_mm: DVec3) {
        match self.landmarks.iter_mut().find(|(n, _)| n == name) {
            Some((_, p)) => *p = point_mm,
            None => self.landmarks.push((name.to_owned(), point_mm)),
        }
    }

    /// The union of the tissues' bounding boxes, mm.
    pub fn bounds(&self) -> Option<(DVec3, DVec3)> {
        self.tissues
            .iter()
            .filter_map(|t| t.mesh.bounds())
            .reduce(|(a0, a1), (b0, b1)| (a0.min(b0), a1.max(b1)))
    }
}

/// One `[[tissue]]` entry of `scene.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TissueEntry {
    /// Unique name.
    pub name: String,
    /// Role.
    pub role: TissueRole,
    /// Mesh file, relative to the scene folder (OBJ, PLY or STL).
    pub mesh: String,
    /// Colour, sRGB 0..1 (the role's default when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub colour: Option<[f32; 3]>,
    /// Opacity 0..1 (the role's default when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opacity: Option<f32>,
}

/// The contents of `scene.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// A name for people.
    #[serde(default)]
    pub name: String,
    /// The frame of every coordinate; only `"LPS mm"` (patient LPS, millimetres) is defined.
    #[serde(default = "default_frame")]
    pub frame: String,
    /// The tissues.
    #[serde(default, rename = "tissue")]
    pub tissues: Vec<TissueEntry>,
    /// Named points, mm.
    #[serde(default)]
    pub landmarks: std::collections::BTreeMap<String, [f64; 3]>,
}

fn default_frame() -> String {
    FRAME.to_owned()
}

/// The only frame `scene.toml` defines: patient LPS, millimetres.
pub const FRAME: &str = "LPS mm";

/// The name of the file that describes a scene folder.
pub const SCENE_FILE: &str = "scene.toml";

impl SceneFile {
    /// Parses and checks `scene.toml` text: known frame, unique non-empty tissue names, mesh
    /// paths that stay inside the folder, colours and opacities within 0..1, finite landmarks.
    pub fn parse(text: &str) -> Result<SceneFile, SceneError> {
        let file: SceneFile =
            toml::from_str(text).map_err(|e| SceneError::BadFile(one_line(&e.to_string())))?;
        file.check()?;
        Ok(file)
    }

    fn check(&self) -> Result<(), SceneError> {
        let bad = |m: String| Err(SceneError::BadFile(m));
        if self.frame != FRAME {
            return bad(format!(
                "frame '{}' is not supported (only \"{FRAME}\")",
                self.frame
            ));
        }
        let mut names = std::collections::BTreeSet::new();
        for t in &self.tissues {
            if t.name.trim().is_empty() {
                return bad("a tissue has an empty name".to_owned());
            }
            if !names.insert(t.name.as_str()) {
                return bad(format!("tissue '{}' is listed twice", t.name));
            }
            let path = std::path::Path::new(&t.mesh);
            let escapes = path.components().any(|c| {
                !matches!(
                    c,
                    std::path::Component::Normal(_) | std::path::Component::CurDir
                )
            });
            if t.mesh.is_empty() || escapes {
                return bad(format!(
                    "tissue '{}': mesh path '{}' must be a relative path inside the scene folder",
                    t.name, t.mesh
                ));
            }
            if let Some(c) = t.colour
                && !c.iter().all(|v| (0.0..=1.0).contains(v))
            {
                return bad(format!(
                    "tissue '{}': colour {c:?} must be within 0..1",
                    t.name
                ));
            }
            if let Some(o) = t.opacity
                && !(0.0..=1.0).contains(&o)
            {
                return bad(format!(
                    "tissue '{}': opacity {o} must be within 0..1",
                    t.name
                ));
            }
        }
        for (name, p) in &self.landmarks {
            if !p.iter().all(|v| v.is_finite()) {
                return bad(format!("landmark '{name}' is not finite: {p:?}"));
            }
        }
        Ok(())
    }

    /// The TOML text of this file.
    pub fn to_toml(&self) -> String {
        // Serialising plain strings, numbers and arrays cannot fail.
        toml::to_string(self).unwrap_or_default()
    }
}

/// The first line of a (possibly multi-line) parser message, trimmed.
fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_documented_example() {
        let text = r#"
            name = "phantom"
            frame = "LPS mm"
            [[tissue]]
            name = "skin"
            role = "skin"
            mesh = "skin.ply"
            colour = [0.87, 0.70, 0.60]
            opacity = 1.0
            [[tissue]]
            name = "subclavian_vein"
            role = "vein"
            mesh = "vein.ply"
            [landmarks]
            insertion_site = [-64.7, 9.4, -33.6]
        "#;
        let f = SceneFile::parse(text).unwrap();
        assert_eq!(f.tissues.len(), 2);
        assert_eq!(f.tissues[1].role, TissueRole::Vein);
        assert_eq!(f.tissues[1].opacity, None);
        assert_eq!(f.landmarks["insertion_site"], [-64.7, 9.4, -33.6]);
        assert_eq!(SceneFile::parse(&f.to_toml()).unwrap(), f);
    }

    #[test]
    fn refuses_bad_files_with_one_line() {
        let cases = [
            ("frame = \"RAS\"", "frame"),
            ("[[tissue]]\nname='a'\nrole='organ'\nmesh='a.ply'", "organ"),
            (
                "[[tissue]]\nname='a'\nrole='skin'\nmesh='../a.ply'",
                "inside the scene folder",
            ),
            (
                "[[tissue]]\nname='a'\nrole='skin'\nmesh='/etc/a.ply'",
                "inside the scene folder",
            ),
            (
                "[[tissue]]\nname='a'\nrole='skin'\nmesh='a.ply'\nopacity=2.0",
                "opacity",
            ),
            (
                "[[tissue]]\nname='a'\nrole='skin'\nmesh='a.ply'\n[[tissue]]\nname='a'\nrole='fat'\nmesh='b.ply'",
                "twice",
            ),
            ("[landmarks]\nx = [1.0, nan, 0.0]", "not finite"),
            ("nonsense = 1", "unknown field"),
        ];
        for (text, needle) in cases {
            let e = SceneFile::parse(text).unwrap_err().to_string();
            assert!(e.contains(needle), "{text:?}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }

    #[test]
    fn a_scene_without_skin_says_so_in_one_line() {
        let scene = Scene {
            name: "bones".to_owned(),
            ..Scene::default()
        };
        let e = scene.skin().unwrap_err();
        assert_eq!(
            e,
            SceneError::NoTissue {
                scene: "bones".to_owned(),
                role: TissueRole::Skin
            }
        );
        assert_eq!(e.to_string(), "scene 'bones' has no tissue with role skin");
    }

    #[test]
    fn roles_from_totalsegmentator_names() {
        use TissueRole::*;
        for (n, r) in [
            ("subclavian_artery_left", Some(Artery)),
            ("aorta", Some(Artery)),
            ("brachiocephalic_trunk", Some(Artery)),
            ("common_carotid_artery_left", Some(Artery)),
            ("subclavian_vein_right", Some(Vein)),
            ("superior_vena_cava", Some(Vein)),
            ("clavicula_right", Some(Bone)),
            ("rib_right_1", Some(Bone)),
            ("lung_upper_lobe_right", Some(Lung)),
            ("liver", None),
        ] {
            assert_eq!(TissueRole::from_structure_name(n), r, "{n}");
        }
    }
}
