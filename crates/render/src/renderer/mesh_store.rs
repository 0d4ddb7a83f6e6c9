//! The renderer's meshes: GPU buffers per mesh in generation-checked slots, their materials
//! and transforms, vertex updates, and the bounds of what is drawn.

use super::Renderer;
use crate::RenderError;
use crate::material::Material;
use crate::mesh::{self, GpuMesh, MeshHandle, OBJECT_FLOATS, VERTEX_STRIDE};
use crate::{pipelines, primitives};
use clem_geom::TriMesh;
use glam::{DMat4, DVec3};

/// Bytes per triangle in the index buffer: 3 × u32.
const TRIANGLE_BYTES: u64 = 12;

/// A place for one mesh; its generation tells a removed mesh's handle from its successor's.
struct Slot {
    generation: u32,
    mesh: Option<GpuMesh>,
}

/// The meshes of a renderer.
#[derive(Default)]
pub(super) struct MeshStore {
    slots: Vec<Slot>,
    /// Packed vertices of the last upload, kept to reuse its allocation.
    scratch: Vec<[f32; 6]>,
}

impl MeshStore {
    /// Puts a mesh in the first free slot (or a new one) and returns its handle.
    fn insert(&mut self, gpu: GpuMesh) -> MeshHandle {
        let slot = match self.slots.iter().position(|s| s.mesh.is_none()) {
            Some(i) => i,
            None => {
                self.slots.push(Slot {
                    generation: 0,
                    mesh: None,
                });
                self.slots.len() - 1
            }
        };
        self.slots[slot].mesh = Some(gpu);
        MeshHandle {
            slot: slot as u32,
            generation: self.slots[slot].generation,
        }
    }

    fn get(&self, h: MeshHandle) -> Result<&GpuMesh, RenderError> {
        self.slots
            .get(h.slot as usize)
            .filter(|s| s.generation == h.generation)
            .and_then(|s| s.mesh.as_ref())
            .ok_or(RenderError::UnknownMesh(h.slot))
    }

    fn get_mut(&mut self, h: MeshHandle) -> Result<&mut GpuMesh, RenderError> {
        self.slots
            .get_mut(h.slot as usize)
            .filter(|s| s.generation == h.generation)
            .and_then(|s| s.mesh.as_mut())
            .ok_or(RenderError::UnknownMesh(h.slot))
    }

    /// The meshes that draw anything this frame, in slot order.
    pub fn drawn(&self) -> impl Iterator<Item = &GpuMesh> {
        self.slots
            .iter()
            .filter_map(|s| s.mesh.as_ref())
            .filter(|m| m.is_drawn())
    }

    /// The world bounds `(min, max)` of the drawn meshes, mm (conservative); `None` when
    /// nothing is drawn.
    pub fn drawn_bounds(&self) -> Option<(DVec3, DVec3)> {
        self.drawn()
            .filter_map(GpuMesh::world_bounds)
            .reduce(|(a, b), (c, d)| (a.min(c), b.max(d)))
    }

    /// A sphere `(centre, radius)`, mm, holding the bounding spheres of the drawn meshes
    /// (Ritter-style merge); `None` when nothing is drawn.
    pub fn drawn_sphere(&self) -> Option<(DVec3, f64)> {
        let mut spheres = self.drawn().filter_map(GpuMesh::world_sphere);
        let first = spheres.next()?;
        Some(spheres.fold(first, |(c, r), (c2, r2)| {
            let d = (c2 - c).length();
            if d + r2 <= r {
                (c, r)
            } else if d + r <= r2 {
                (c2, r2)
            } else {
                let nr = 0.5 * (d + r + r2);
                let nc = if d > 0.0 {
                    c + (c2 - c) * ((nr - r) / d)
                } else {
                    c
                };
                (nc, nr)
            }
        }))
    }
}

impl Renderer {
    /// Adds a mesh with area-weighted vertex normals ([`TriMesh::vertex_normals`]).
    pub fn add_mesh(
        &mut self,
        mesh: &TriMesh,
        material: Material,
    ) -> Result<MeshHandle, RenderError> {
        self.add_mesh_raw(
            mesh.positions(),
            &mesh.vertex_normals(),
            mesh.triangles(),
            material,
        )
    }

    /// Adds a mesh from positions (mm), per-vertex normals and triangles.
    pub fn add_mesh_raw(
        &mut self,
        positions: &[DVec3],
        normals: &[DVec3],
        triangles: &[[u32; 3]],
        material: Material,
    ) -> Result<MeshHandle, RenderError> {
        mesh::check_vertices(positions, normals)?;
        mesh::check_indices(triangles, positions.len())?;
        let max = self.device.limits().max_buffer_size;
        let vertex_bytes = positions.len() as u64 * VERTEX_STRIDE;
        let index_bytes = triangles.len() as u64 * TRIANGLE_BYTES;
        for bytes in [vertex_bytes, index_bytes] {
            if bytes > max {
                return Err(RenderError::MeshTooLarge { bytes, max });
            }
        }
        let index_count = u32::try_from(triangles.len() * 3).map_err(|_| {
            RenderError::BadVertices(format!("{} triangles are too many", triangles.len()))
        })?;
        let vertices = self.gpu_buffer(
            "clem mesh vertices",
            vertex_bytes.max(VERTEX_STRIDE),
            wgpu::BufferUsages::VERTEX,
        );
        mesh::pack_vertices(positions, normals, &mut self.meshes.scratch);
        if !self.meshes.scratch.is_empty() {
            self.queue
                .write_buffer(&vertices, 0, bytemuck::cast_slice(&self.meshes.scratch));
        }
        let indices = self.gpu_buffer(
            "clem mesh indices",
            index_bytes.max(TRIANGLE_BYTES),
            wgpu::BufferUsages::INDEX,
        );
        if !triangles.is_empty() {
            self.queue
                .write_buffer(&indices, 0, bytemuck::cast_slice(triangles));
        }
        let material = material.sanitised();
        let world_from_model = DMat4::IDENTITY;
        let uniform =
            pipelines::uniform_buffer(&self.device, "clem object", (OBJECT_FLOATS * 4) as u64);
        self.queue.write_buffer(
            &uniform,
            0,
            bytemuck::cast_slice(&mesh::object_uniform(&world_from_model, &material)),
        );
        let bind_group = pipelines::uniform_bind_group(
            &self.device,
            "clem object",
            &self.pipelines.object_layout,
            &uniform,
        );
        Ok(self.meshes.insert(GpuMesh {
            vertices,
            indices,
            index_count,
            vertex_count: positions.len() as u32,
            material,
            world_from_model,
            uniform,
            bind_group,
            bounds: mesh::bounds_of(positions),
        }))
    }

    /// Adds the built-in needle ([`primitives::needle_mesh`], unit length; place it with
    /// [`Renderer::set_transform`] and [`primitives::needle_transform`]).
    pub fn add_needle(
        &mut self,
        radius_mm: f64,
        material: Material,
    ) -> Result<MeshHandle, RenderError> {
        self.add_mesh(&primitives::needle_mesh(radius_mm, 24), material)
    }

    /// Adds the built-in stylus tip, a sphere of `radius_mm` about the origin; place it with
    /// [`Renderer::set_transform`]`(h, DMat4::from_translation(tip_mm))`.
    pub fn add_stylus_tip(
        &mut self,
        radius_mm: f64,
        material: Material,
    ) -> Result<MeshHandle, RenderError> {
        self.add_mesh(&primitives::sphere_mesh(radius_mm, 3), material)
    }

    /// Removes a mesh and frees its buffers; the handle becomes invalid.
    pub fn remove_mesh(&mut self, h: MeshHandle) -> Result<(), RenderError> {
        self.meshes.get(h)?;
        let slot = &mut self.meshes.slots[h.slot as usize];
        slot.mesh = None;
        slot.generation = slot.generation.wrapping_add(1);
        Ok(())
    }

    /// Number of meshes held.
    pub fn mesh_count(&self) -> usize {
        self.meshes
            .slots
            .iter()
            .filter(|s| s.mesh.is_some())
            .count()
    }

    /// Number of vertices of a mesh.
    pub fn vertex_count(&self, h: MeshHandle) -> Result<usize, RenderError> {
        Ok(self.meshes.get(h)?.vertex_count as usize)
    }

    /// Overwrites vertices `first_vertex .. first_vertex + positions.len()` of a mesh with new
    /// positions (mm) and normals, uploading only that range (one `Queue::write_buffer`).
    /// [`VertexNormals`](crate::VertexNormals) computes the normals of a changed range.
    pub fn update_vertices(
        &mut self,
        h: MeshHandle,
        first_vertex: usize,
        positions: &[DVec3],
        normals: &[DVec3],
    ) -> Result<(), RenderError> {
        mesh::check_vertices(positions, normals)?;
        let count = self.meshes.get(h)?.vertex_count as usize;
        let end = first_vertex.checked_add(positions.len());
        if end.is_none_or(|e| e > count) {
            return Err(RenderError::BadVertices(format!(
                "range {first_vertex}..{first_vertex}+{} exceeds the mesh's {count} vertices",
                positions.len(),
            )));
        }
        if positions.is_empty() {
            return Ok(());
        }
        mesh::pack_vertices(positions, normals, &mut self.meshes.scratch);
        let gpu = self.meshes.get(h)?;
        self.queue.write_buffer(
            &gpu.vertices,
            first_vertex as u64 * VERTEX_STRIDE,
            bytemuck::cast_slice(&self.meshes.scratch),
        );
        let range_bounds = mesh::bounds_of(positions);
        let gpu = self.meshes.get_mut(h)?;
        gpu.bounds = match (gpu.bounds, range_bounds) {
            (Some((lo, hi)), Some((a, b))) => Some((lo.min(a), hi.max(b))),
            (b, None) | (None, b) => b,
        };
        Ok(())
    }

    /// The material of a mesh.
    pub fn material(&self, h: MeshHandle) -> Result<Material, RenderError> {
        Ok(self.meshes.get(h)?.material)
    }

    /// Replaces the material of a mesh (takes effect at the next frame).
    pub fn set_material(&mut self, h: MeshHandle, material: Material) -> Result<(), RenderError> {
        self.meshes.get_mut(h)?.material = material.sanitised();
        self.write_object(h)
    }

    /// Shows or hides a mesh.
    pub fn set_visible(&mut self, h: MeshHandle, visible: bool) -> Result<(), RenderError> {
        let m = Material {
            visible,
            ..self.material(h)?
        };
        self.set_material(h, m)
    }

    /// Sets a mesh's opacity (clamped to `[0, 1]`); below 1 it is drawn in the transparent pass.
    pub fn set_opacity(&mut self, h: MeshHandle, opacity: f32) -> Result<(), RenderError> {
        let m = self.material(h)?.with_opacity(opacity);
        self.set_material(h, m)
    }

    /// Places a mesh in the world (default identity), e.g. the needle each frame with
    /// [`primitives::needle_transform`]. A non-finite matrix is refused.
    pub fn set_transform(
        &mut self,
        h: MeshHandle,
        world_from_model: DMat4,
    ) -> Result<(), RenderError> {
        if !world_from_model.is_finite() {
            return Err(RenderError::BadParameter {
                name: "world_from_model",
                value: f64::NAN,
                why: "all matrix entries must be finite",
            });
        }
        self.meshes.get_mut(h)?.world_from_model = world_from_model;
        self.write_object(h)
    }

    /// The world bounds `(min, max)` of the drawn meshes (conservative), `None` when nothing is drawn.
    pub fn scene_bounds(&self) -> Option<(DVec3, DVec3)> {
        self.meshes.drawn_bounds()
    }

    /// A buffer of `size` bytes for `usage` that uploads write into.
    fn gpu_buffer(&self, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: usage | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Uploads a mesh's uniform: its transform and material.
    fn write_object(&self, h: MeshHandle) -> Result<(), RenderError> {
        let gpu = self.meshes.get(h)?;
        self.queue.write_buffer(
            &gpu.uniform,
            0,
            bytemuck::cast_slice(&mesh::object_uniform(&gpu.world_from_model, &gpu.material)),
        );
        Ok(())
    }
}
