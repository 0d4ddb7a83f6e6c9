//! Building the scene off the UI thread: the built-in phantom (cached after the first start),
//! a scene folder, or a CT; then what the frame loop needs from it (the skin's deformer, ray
//! caster and normal incidence). The window shows the steps as they come.

use crate::scene_cache::{builtin_scene, builtin_scene_is_cached, default_cache_root};
use anyhow::{Context, Result};
use clem_anatomy::{SceneOptions, scene_from_ct};
use clem_geom::RayCaster;
use clem_io::read_scene;
use clem_render::SkinUploader;
use clem_scene::{Scene, landmark};
use clem_sim::SessionConfig;
use glam::DVec3;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use std::time::Instant;

/// Where the scene comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SceneSource {
    /// The built-in phantom.
    Builtin,
    /// A scene folder (scene.toml and meshes).
    Dir(PathBuf),
    /// A CT: a DICOM series folder or a NIfTI file.
    Ct(PathBuf),
}

impl SceneSource {
    /// What the loading screen says is being loaded.
    pub fn describe(&self) -> String {
        match self {
            Self::Builtin => {
                if builtin_scene_is_cached(default_cache_root().as_deref()) {
                    "reading the built-in phantom (cached)".to_owned()
                } else {
                    "building the built-in phantom (first start: a few seconds; cached after)"
                        .to_owned()
                }
            }
            Self::Dir(d) => format!("reading the scene {}", d.display()),
            Self::Ct(p) => format!("building a scene from the CT {}", p.display()),
        }
    }
}

/// A scene with what the frame loop needs, built on the loader thread.
#[derive(Debug)]
pub struct PreparedScene {
    /// The scene.
    pub scene: Scene,
    /// Index of the skin in `scene.tissues`.
    pub skin_index: usize,
    /// The session configuration (shipped parameters).
    pub config: SessionConfig,
    /// Ray casts against the skin at rest (hover picking).
    pub caster: RayCaster,
    /// Uploads the skin's moved vertices and their normals.
    pub uploader: SkinUploader,
    /// A point on the skin to start at (the insertion site, or the skin nearest the front of
    /// the scene's centre), mm.
    pub start_mm: DVec3,
    /// The skin's outward normal there (unit, roughly).
    pub start_normal: DVec3,
}

/// Builds or reads the scene.
pub fn load_scene(source: &SceneSource, progress: &mut dyn FnMut(&str)) -> Result<Scene> {
    match source {
        SceneSource::Builtin => {
            progress("phantom: CT, label map, surfaces");
            let (scene, _cached) = builtin_scene(default_cache_root().as_deref())
                .context("cannot build the built-in phantom scene")?;
            Ok(scene)
        }
        SceneSource::Dir(dir) => {
            progress("reading meshes");
            read_scene(dir).with_context(|| format!("cannot read the scene {}", dir.display()))
        }
        SceneSource::Ct(path) => {
            progress("reading the CT");
            let volume = read_ct(path)?;
            let name = path
                .file_name()
                .map_or_else(|| "ct".to_owned(), |n| n.to_string_lossy().into_owned());
            let name = name
                .trim_end_matches(".gz")
                .trim_end_matches(".nii")
                .to_owned();
            let (scene, _report) =
                scene_from_ct(&name, &volume, &[], &SceneOptions::default(), progress)
                    .with_context(|| format!("cannot build a scene from {}", path.display()))?;
            Ok(scene)
        }
    }
}

fn read_ct(path: &Path) -> Result<clem_geom::Volume<f32>> {
    if path.is_dir() {
        Ok(clem_io::read_dicom_series(path, None)
            .with_context(|| format!("cannot read the DICOM series in {}", path.display()))?
            .volume)
    } else {
        clem_io::read_nifti(path).with_context(|| format!("cannot read the CT {}", path.display()))
    }
}

/// Indexes the skin of `scene` for the frame loop.
pub fn prepare(scene: Scene, config: SessionConfig) -> Result<PreparedScene> {
    let skin_index = scene
        .tissues
        .iter()
        .position(|t| t.role == clem_scene::TissueRole::Skin)
        .with_context(|| format!("scene '{}' has no tissue with role skin", scene.name))?;
    let skin = &scene.tissues[skin_index].mesh;
    let caster = RayCaster::new(skin).context("cannot index the skin for picking")?;
    let uploader = SkinUploader::new(skin);
    let (start_mm, start_normal) = start_point(&scene, &caster);
    Ok(PreparedScene {
        scene,
        skin_index,
        config,
        caster,
        uploader,
        start_mm,
        start_normal,
    })
}

/// The insertion site, or where a ray from the front (−y) through the scene's centre meets
/// the skin; with the skin's outward normal taken as anterior (−y).
fn start_point(scene: &Scene, caster: &RayCaster) -> (DVec3, DVec3) {
    let outward = DVec3::NEG_Y;
    if let Some(p) = scene.landmark(landmark::INSERTION_SITE) {
        return (p, outward);
    }
    let (lo, hi) = scene.bounds().unwrap_or((DVec3::ZERO, DVec3::ZERO));
    let c = 0.5 * (lo + hi);
    let from = DVec3::new(c.x, lo.y - 100.0, c.z);
    let p = caster
        .cast(from, DVec3::Y, (hi.y - lo.y) + 200.0)
        .map_or(DVec3::new(c.x, lo.y, c.z), |h| h.point);
    (p, outward)
}

/// A message from the loader thread.
#[derive(Debug)]
pub enum LoadEvent {
    /// A step started.
    Step(String),
    /// Done.
    Done(Box<Result<PreparedScene>>),
}

/// A scene being built on a background thread.
#[derive(Debug)]
pub struct Loader {
    /// What is being loaded, for the screen.
    pub what: String,
    /// The step in progress.
    pub step: String,
    /// When it started.
    pub started: Instant,
    rx: Receiver<LoadEvent>,
}

impl Loader {
    /// Starts building `source` on its own thread for a session with `config`; `wake` is
    /// called after each message (to
    /// repaint the window).
    pub fn start(
        source: SceneSource,
        config: SessionConfig,
        wake: impl Fn() + Send + 'static,
    ) -> Self {
        let (tx, rx) = channel();
        let what = source.describe();
        let spawned = std::thread::Builder::new()
            .name("clem scene loader".to_owned())
            .spawn(move || {
                let send = |e: LoadEvent| {
                    let _ = tx.send(e);
                    wake();
                };
                let result = (|| -> Result<PreparedScene> {
                    let scene = load_scene(&source, &mut |s| send(LoadEvent::Step(s.to_owned())))?;
                    send(LoadEvent::Step("indexing the skin".to_owned()));
                    prepare(scene, config)
                })();
                send(LoadEvent::Done(Box::new(result)));
            });
        let rx = match spawned {
            Ok(_) => rx,
            Err(e) => {
                let (tx, rx) = channel();
                let _ = tx.send(LoadEvent::Done(Box::new(Err(
                    anyhow::Error::new(e).context("cannot start the loader thread")
                ))));
                rx
            }
        };
        Self {
            what,
            step: "starting".to_owned(),
            started: Instant::now(),
            rx,
        }
    }

    /// Takes the messages so far; `Some` once the scene is ready (or failed, with the causes
    /// kept as the error's chain: `{:#}` shows them on one line).
    pub fn poll(&mut self) -> Option<Result<PreparedScene>> {
        loop {
            match self.rx.try_recv() {
                Ok(LoadEvent::Step(s)) => self.step = s,
                Ok(LoadEvent::Done(r)) => return Some(*r),
                Err(TryRecvError::Empty) => return None,
                Err(TryRecvError::Disconnected) => {
                    return Some(Err(anyhow::anyhow!(
                        "the scene loader stopped unexpectedly"
                    )));
                }
            }
        }
    }
}
