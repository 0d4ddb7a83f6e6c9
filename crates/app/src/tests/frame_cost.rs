//! The per-frame CPU path without a window (`measure_frame_cost`, behind `clem bench`) runs
//! on the built-in phantom and reports what it moved and uploaded.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::tests::common::phantom;
use crate::{FrameCostOptions, measure_frame_cost};

#[test]
fn frame_cost_on_the_phantom() {
    let scene = phantom();
    let cost = measure_frame_cost(
        scene,
        &FrameCostOptions {
            frames: 8,
            render_size: Some((160, 120)),
            ..FrameCostOptions::default()
        },
    )
    .unwrap();
    println!("{:#}", cost.to_json());
    assert_eq!(cost.frames, 8);
    assert!(cost.uploaded_vertices_mean > 10.0, "{cost:?}");
    assert!(cost.uploaded_vertices_mean < cost.skin_vertices as f64);
    for q in [cost.deform, cost.upload, cost.ui, cost.cpu_total] {
        assert!(q.p50_us > 0.0 && q.p50_us <= q.max_us && q.max_us.is_finite());
    }
    assert!(cost.cpu_total.p50_us >= cost.deform.p50_us);
    let json = cost.to_json();
    assert!(json["render"]["p50_us"].as_f64().unwrap() > 0.0);
    assert_eq!(json["render_size"], "160x120");
}
