//! One skin mesh, shared (issue 15 item 2): a copy of the scene (the ultrasound thread's, the
//! recorder's) costs next to nothing, and what a session builds around the skin (the needle's
//! ray casts, the tissue index, the drawn skin's deformer) holds the skin's arrays once, not
//! again per holder. Heap bytes held, counted by `allocation_counter` (its global allocator)
//! on the thread that builds them, as `LiveSession::start` does before its servo starts.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::phantom;
use clem_sim::layers::TissueIndex;
use clem_sim::{Session, SessionConfig, SkinView};
use std::sync::Arc;

/// The heap bytes of a mesh's two arrays: 24 per vertex (three f64), 12 per triangle.
fn mesh_bytes(mesh: &clem_geom::TriMesh) -> i64 {
    (mesh.vertex_count() * 24 + mesh.triangle_count() * 12) as i64
}

#[test]
fn the_skin_is_held_once_by_the_scene_and_the_session_around_it() {
    let scene = phantom().clone();
    let config = SessionConfig::shipped().unwrap();
    let skin = scene.skin().unwrap();
    let skin_bytes = mesh_bytes(&skin.mesh);
    let all_bytes: i64 = scene.tissues.iter().map(|t| mesh_bytes(&t.mesh)).sum();

    let mut copy = None;
    let cloned = allocation_counter::measure(|| copy = Some(scene.clone()));
    let mut index = None;
    let indexed = allocation_counter::measure(|| {
        index = Some(Arc::new(TissueIndex::new(&scene).unwrap()));
    });
    let index = index.unwrap();
    let mut session = None;
    let started = allocation_counter::measure(|| {
        session = Some(Session::with_index(&scene, Arc::clone(&index), config.clone()).unwrap());
    });
    let mut view = None;
    let viewed = allocation_counter::measure(|| {
        view = Some(SkinView::new(&skin.mesh, config.skin.clone()).unwrap());
    });
    println!(
        "skin {} vertices, {} triangles: {:.1} MB; all tissues {:.1} MB",
        skin.mesh.vertex_count(),
        skin.mesh.triangle_count(),
        skin_bytes as f64 / 1e6,
        all_bytes as f64 / 1e6
    );
    println!(
        "held by a copy of the scene: {:.3} MB ({:.4} of its meshes)",
        cloned.bytes_current as f64 / 1e6,
        cloned.bytes_current as f64 / all_bytes as f64
    );
    let mb = |b: i64| b as f64 / 1e6;
    println!(
        "held by the tissue index (every tissue's BVH): {:.1} MB ({:.2} × all the meshes)",
        mb(indexed.bytes_current),
        indexed.bytes_current as f64 / all_bytes as f64
    );
    println!(
        "held by the session beside the index: {:.1} MB",
        mb(started.bytes_current)
    );
    println!(
        "held by the drawn skin (its deformer): {:.1} MB ({:.2} × the skin)",
        mb(viewed.bytes_current),
        viewed.bytes_current as f64 / skin_bytes as f64
    );
    // A copy of the scene holds its names and landmarks, not its meshes.
    assert!(
        cloned.bytes_current < all_bytes / 100,
        "a copy of the scene holds {} bytes of {} in meshes",
        cloned.bytes_current,
        all_bytes
    );
    // The drawn skin holds its deformed positions and the spatial index's cell-sorted copy,
    // not the rest shape again: 1.38 × the skin here, 1.88 when it copied the rest shape.
    assert!(
        viewed.bytes_current < skin_bytes * 8 / 5,
        "the drawn skin holds {} bytes for a skin of {}",
        viewed.bytes_current,
        skin_bytes
    );
    // The copy, the index and the drawn skin read the scene's own arrays.
    let own = skin.mesh.shared_positions();
    let copy = copy.unwrap();
    assert!(Arc::ptr_eq(
        own,
        copy.skin().unwrap().mesh.shared_positions()
    ));
    assert!(Arc::ptr_eq(own, index.skin_mesh().shared_positions()));
    assert!(Arc::ptr_eq(
        skin.mesh.shared_triangles(),
        index.skin_mesh().shared_triangles()
    ));
    drop((session, view, index));
}
