//! The one path by which a deforming mesh (the skin) reaches the GPU: the moved vertices, their
//! one-ring (whose normals change with them), their normals, written in runs.

use crate::normals::VertexNormals;
use crate::{MeshHandle, RenderError, Renderer};
use clem_geom::DVec3;
use std::ops::Range;

/// Gaps of at most this many unchanged vertices between two changed ones are uploaded with
/// them (one longer write is cheaper than another write call).
pub const RUN_GAP: usize = 32;

/// What one skin upload sent.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct UploadStats {
    /// Vertices written (the moved ones, the neighbours whose normals changed, and the
    /// short gaps between them).
    pub vertices: usize,
    /// Separate writes (runs of nearby indices).
    pub runs: usize,
    /// The index span of the runs.
    pub span: Range<usize>,
}

/// Uploads only the skin vertices a deformation moved, with their normals: the deformer
/// reports exactly the vertices that moved (`clem_model::Deformer::apply`, the live session's
/// `LiveFrame::moved`); the uploader adds their edge neighbours (whose normals change too) and
/// writes the result as runs of nearby indices, with no allocation once its buffers have
/// grown. No copy of the skin is kept to compare against. The one way a deforming mesh
/// reaches the GPU (the trainer, `clem render`, `clem bench`).
#[derive(Debug)]
pub struct SkinUploader {
    normals: VertexNormals,
    adjacency: clem_geom::Adjacency,
    stamp: Vec<u32>,
    frame: u32,
    affected: Vec<u32>,
    normal_buf: Vec<DVec3>,
}

impl SkinUploader {
    /// Indexes the skin at rest (as first uploaded).
    pub fn new(skin: &clem_geom::TriMesh) -> Self {
        Self {
            normals: VertexNormals::new(skin),
            adjacency: skin.adjacency(),
            stamp: vec![0; skin.vertex_count()],
            frame: 0,
            affected: Vec::new(),
            normal_buf: Vec::new(),
        }
    }

    /// Uploads the vertices `moved` (indices into `positions`, repeats allowed) and their
    /// neighbours, with the normals around them.
    pub fn upload(
        &mut self,
        renderer: &mut Renderer,
        skin: MeshHandle,
        positions: &[DVec3],
        moved: &[u32],
    ) -> Result<UploadStats, RenderError> {
        if positions.len() != self.stamp.len() {
            return Err(RenderError::BadVertices(format!(
                "the skin has {} vertices but the uploader {}",
                positions.len(),
                self.stamp.len()
            )));
        }
        self.frame = self.frame.wrapping_add(1).max(1);
        self.affected.clear();
        for &i in moved {
            if i as usize >= positions.len() {
                return Err(RenderError::BadVertices(format!(
                    "moved vertex {i} of a skin of {} vertices",
                    positions.len()
                )));
            }
            for &v in std::iter::once(&i).chain(self.adjacency.neighbours(i as usize)) {
                if self.stamp[v as usize] != self.frame {
                    self.stamp[v as usize] = self.frame;
                    self.affected.push(v);
                }
            }
        }
        self.affected.sort_unstable();
        let mut stats = UploadStats::default();
        let mut k = 0;
        while k < self.affected.len() {
            let start = self.affected[k] as usize;
            let mut last = start;
            k += 1;
            while k < self.affected.len() && self.affected[k] as usize <= last + RUN_GAP + 1 {
                last = self.affected[k] as usize;
                k += 1;
            }
            let run = start..last + 1;
            self.normals
                .normals_in_range(positions, run.clone(), &mut self.normal_buf);
            renderer.update_vertices(skin, run.start, &positions[run.clone()], &self.normal_buf)?;
            if stats.runs == 0 {
                stats.span = run.clone();
            }
            stats.span.end = run.end;
            stats.vertices += run.len();
            stats.runs += 1;
        }
        Ok(stats)
    }
}
