//! B-mode frame time on the built-in phantom: 256×256 and 512×512 short-axis frames at the
//! insertion site with the probe pressed 8 mm (the targets: under 10 ms and 30 ms on
//! a 2-core CPU in release).

use clem_anatomy::builtin_scene;
use clem_scene::landmark;
use clem_ultrasound::{FrameRequest, Imaging, ProbePlane, UltrasoundScene};
use criterion::{Criterion, criterion_group, criterion_main};

fn frames(c: &mut Criterion) {
    let Ok(scene) = builtin_scene() else {
        eprintln!("skipped: the built-in scene could not be built");
        return;
    };
    let (Ok(us), Some(site)) = (
        UltrasoundScene::new(&scene),
        scene.landmark(landmark::INSERTION_SITE),
    ) else {
        eprintln!("skipped: the built-in scene has no skin or insertion site");
        return;
    };
    let Ok(pose) = us.place_probe(site, ProbePlane::Short, None) else {
        eprintln!("skipped: the probe cannot be placed at the insertion site");
        return;
    };
    for size in [256u32, 512] {
        let req = FrameRequest {
            pose,
            press_mm: 8.0,
            needle: None,
            time_s: 0.0,
            imaging: Imaging {
                width_px: size,
                height_px: size,
                ..Imaging::default()
            },
        };
        c.bench_function(&format!("bmode_{size}x{size}"), |b| {
            b.iter(|| us.render(&req).map(|f| f.pixels.len()).unwrap_or(0))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = frames
}
criterion_main!(benches);
