//! Marching cubes on a [`Volume`]: a parallel, topologically consistent extraction of an iso
//! surface as an indexed triangle mesh in world coordinates.
//!
//! **Convention.** A sample is *inside* when its value is strictly above the level (NaN samples
//! are outside), as in scikit-image. Triangles are wound counter-clockwise seen from outside,
//! so their normals point from inside to outside (towards decreasing values) and a closed
//! surface around an inside region has positive signed volume.
//!
//! **Topology.** The triangulation of a cell is derived, not copied from the classic table: on
//! each cube face the crossing points are joined into segments, and on an *ambiguous* face (two
//! diagonally opposite inside corners) the asymptotic decider of Nielson & Hamann picks whether
//! the inside corners are joined (the bilinear saddle is inside iff `a·c > b·d`, with `a, c`
//! the inside and `b, d` the outside values relative to the level). The decision depends on the
//! face's four values only, so the two cells sharing a face always agree, and the surface is
//! closed (every edge on exactly two triangles) wherever it does not reach the volume's border.
//! The segments of a cell form closed loops on the cube; each loop becomes a triangle fan from a
//! corner chosen so that no diagonal joins two crossings on one cube face (the neighbour could
//! draw the same diagonal, putting four triangles on an edge); the few long loops without such
//! a corner are fanned around an extra vertex inside the cell, as in Lewiner et al.'s
//! tables. Face ambiguities are thus resolved as scikit-image's default (Lewiner) does; interior
//! ambiguities (a tunnel through a cell) are always resolved as separate sheets, which is where
//! the two can differ (on pure noise by about 2 % in counts, on CT surfaces by < 0.02 %).
//!
//! **Vertices** are one per crossed grid edge, shared by every cell around the edge. When a
//! sample equals the level exactly, several edge vertices coincide at that sample; triangles
//! with two coincident corners (zero area) are dropped and their coincident vertices merged
//! (as scikit-image's `allow_degenerate=False`). That keeps the mesh free of holes (every edge
//! is still traversed equally often in each direction), though a merged vertex can pinch two
//! sheets together, so an edge there may carry four triangles.
//!
//! **Parallelism.** Slabs of cells (between z-planes `k` and `k + 1`) run in parallel (rayon),
//! each with per-thread flat scratch arrays (no hashing). Slab `k` owns the vertices of plane
//! `k`'s x and y edges and of the z edges up to plane `k + 1` (the last slab also owns the last
//! plane's), numbered in a fixed scan order; it numbers plane `k + 1`'s x and y edges in that
//! same order, which is the order the next slab gives its own, so after a prefix sum over the
//! slabs' vertex counts both refer to the same shared vertices on their common plane.

use crate::AnatomyError;
use clem_geom::{DVec3, TriMesh, Volume};
use rayon::prelude::*;
use std::sync::OnceLock;

/// No vertex on this grid edge.
const NONE: u32 = u32::MAX;

/// Extracts the iso surface `value = level` of `volume` as a triangle mesh in world coordinates
/// (through the volume's origin, spacing and direction; mm).
///
/// Inside is `value > level`; normals point outwards (towards lower values). See the module
/// documentation for topology and degenerate triangles. A level inside the data range with no
/// crossing (e.g. the maximum) gives a mesh with no faces.
///
/// # Errors
/// [`AnatomyError::TooSmall`] if an axis has fewer than 2 samples, [`AnatomyError::BadLevel`]
/// for a NaN or infinite level, [`AnatomyError::AllNaN`] if every sample is NaN,
/// [`AnatomyError::LevelOutsideData`] for a level outside `[min, max]` of the samples (NaN ignored),
/// [`AnatomyError::Mesh`] if the mesh has more vertices than `u32` can index.
pub fn marching_cubes<T>(volume: &Volume<T>, level: f64) -> Result<TriMesh, AnatomyError>
where
    T: Copy + Into<f64> + Send + Sync,
{
    let dims = volume.dims();
    if dims.iter().any(|&n| n < 2) {
        return Err(AnatomyError::TooSmall(dims));
    }
    if !level.is_finite() {
        return Err(AnatomyError::BadLevel(level));
    }
    let data = volume.data();
    // Slab-local vertex numbers carry a flag bit: a slab has at most 3 edge vertices per sample
    // and one extra vertex per cell.
    let nxy = dims[0] * dims[1];
    if nxy.saturating_mul(4) >= NEXT_PLANE as usize {
        return Err(clem_geom::GeomError::TooManyVertices(nxy.saturating_mul(4)).into());
    }
    let grid = Grid {
        data,
        nx: dims[0],
        ny: dims[1],
        nz: dims[2],
        level,
    };
    let tables = tables();

    let flip = volume.direction().determinant() < 0.0;
    let slabs: Vec<Slab> = (0..grid.nz - 1)
        .into_par_iter()
        .map_init(
            || Scratch::new(dims[0], dims[1]),
            |scratch, k| grid.slab(k, tables, flip, scratch),
        )
        .collect();
    let (min, max) = slabs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
            (lo.min(s.range.0), hi.max(s.range.1))
        });
    if min > max {
        return Err(AnatomyError::AllNaN);
    }
    if level < min || level > max {
        return Err(AnatomyError::LevelOutsideData { level, min, max });
    }
    let (positions, triangles) = gather(volume, &slabs)?;
    drop(slabs);
    let (positions, triangles) = remove_degenerate(positions, triangles);
    Ok(TriMesh::new(positions, triangles)?)
}

/// The slabs gathered into one mesh in parallel: vertices to world coordinates (through the
/// volume's origin, spacing and direction), slab-local vertex numbers to global ones.
fn gather<T>(
    volume: &Volume<T>,
    slabs: &[Slab],
) -> Result<(Vec<DVec3>, Vec<[u32; 3]>), AnatomyError> {
    // Slab k owns the vertices of plane k's x and y edges and of the z edges up to plane k + 1
    // (the last slab also owns the last plane's); offsets[k] is its first global index.
    let mut offsets = Vec::with_capacity(slabs.len() + 1);
    let mut total = 0usize;
    for slab in slabs {
        offsets.push(total);
        total += slab.vertices.len();
    }
    offsets.push(total);
    if total >= NONE as usize {
        return Err(clem_geom::GeomError::TooManyVertices(total).into());
    }
    let [sx, sy, sz] = volume.spacing_mm();
    let origin = volume.origin_mm();
    let dir = volume.direction();
    let n_tri = slabs.iter().map(|s| s.triangles.len()).sum();
    let mut positions = vec![DVec3::ZERO; total];
    let mut triangles = vec![[0u32; 3]; n_tri];
    {
        let mut pos_chunks = Vec::with_capacity(slabs.len());
        let mut tri_chunks = Vec::with_capacity(slabs.len());
        let (mut pos_rest, mut tri_rest) = (positions.as_mut_slice(), triangles.as_mut_slice());
        for slab in slabs {
            let (p, rest) = pos_rest.split_at_mut(slab.vertices.len());
            pos_chunks.push(p);
            pos_rest = rest;
            let (t, rest) = tri_rest.split_at_mut(slab.triangles.len());
            tri_chunks.push(t);
            tri_rest = rest;
        }
        slabs
            .par_iter()
            .zip(pos_chunks)
            .zip(tri_chunks)
            .enumerate()
            .for_each(|(k, ((slab, pos), tri))| {
                for (out, p) in pos.iter_mut().zip(&slab.vertices) {
                    *out = origin + dir * DVec3::new(p[0] * sx, p[1] * sy, p[2] * sz);
                }
                // Both offsets are below u32::MAX (checked above).
                let (own, up) = (offsets[k] as u32, offsets[k + 1] as u32);
                for (out, t) in tri.iter_mut().zip(&slab.triangles) {
                    *out = t.map(|v| {
                        if v & NEXT_PLANE != 0 {
                            up + (v & !NEXT_PLANE)
                        } else {
                            own + v
                        }
                    });
                }
            });
    }
    Ok((positions, triangles))
}

/// The samples and level, with the flat-index arithmetic.
struct Grid<'a, T> {
    data: &'a [T],
    nx: usize,
    ny: usize,
    nz: usize,
    level: f64,
}

/// Interpolation parameter of the crossing between values `a` and `b` (one of them above the
/// level), in `[0, 1]`; a NaN end gives the midpoint.
#[inline]
fn crossing(a: f64, b: f64, level: f64) -> f64 {
    let t = (level - a) / (b - a);
    if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.5
    }
}

/// What one slab of cells produces: the vertices it owns (index space) and its triangles, with
/// slab-local vertex numbers (flagged with [`NEXT_PLANE`] for the next slab's vertices).
struct Slab {
    vertices: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    /// Smallest and largest sample (NaN ignored) of plane `k` (and of the last plane, for the
    /// last slab).
    range: (f64, f64),
}

/// Eight bytes as a little-endian word (`c` has exactly 8 bytes: a `chunks_exact(8)` chunk).
#[inline]
fn word(c: &[u8]) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(c);
    u64::from_le_bytes(w)
}

/// Calls `f(n)` for every `n` with `a[n] != b[n]` (in increasing order), skipping equal runs
/// eight bytes at a time.
#[inline]
fn for_each_diff(a: &[u8], b: &[u8], mut f: impl FnMut(usize)) {
    let len = a.len().min(b.len());
    let (a, b) = (&a[..len], &b[..len]);
    let mut n = 0;
    for (ca, cb) in a.chunks_exact(8).zip(b.chunks_exact(8)) {
        let mut w = word(ca) ^ word(cb);
        while w != 0 {
            let byte = w.trailing_zeros() / 8;
            f(n + byte as usize);
            w &= !(0xff << (byte * 8));
        }
        n += 8;
    }
    for m in n..len {
        if a[m] != b[m] {
            f(m);
        }
    }
}

/// Per-thread buffers for [`Grid::slab`]. The edge-number arrays are never cleared: a cell only
/// reads the numbers of its crossed edges, which the slab has just written.
struct Scratch {
    m0: Vec<u8>,
    m1: Vec<u8>,
    xs: [Vec<u32>; 2],
    ys: [Vec<u32>; 2],
    zs: Vec<u32>,
    col: Vec<u8>,
}

impl Scratch {
    fn new(nx: usize, ny: usize) -> Self {
        Self {
            m0: vec![0; nx * ny],
            m1: vec![0; nx * ny],
            xs: [vec![NONE; (nx - 1) * ny], vec![NONE; (nx - 1) * ny]],
            ys: [vec![NONE; nx * (ny - 1)], vec![NONE; nx * (ny - 1)]],
            zs: vec![NONE; nx * ny],
            col: vec![0; nx],
        }
    }
}

/// Flag on a slab-local vertex number: the vertex belongs to the next slab (plane `k + 1`).
const NEXT_PLANE: u32 = 1 << 31;

impl<T: Copy + Into<f64>> Grid<'_, T> {
    #[inline]
    fn value(&self, n: usize) -> f64 {
        self.data[n].into()
    }

    /// Inside flags (1 when above the level) of plane `k`.
    fn mask(&self, k: usize, out: &mut [u8]) {
        let nxy = self.nx * self.ny;
        let level = self.level;
        for (m, v) in out.iter_mut().zip(&self.data[k * nxy..(k + 1) * nxy]) {
            *m = u8::from((*v).into() > level);
        }
    }

    /// Smallest and largest sample of plane `k`, NaN ignored (`(inf, -inf)` when all are NaN).
    fn range(&self, k: usize) -> (f64, f64) {
        let nxy = self.nx * self.ny;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in &self.data[k * nxy..(k + 1) * nxy] {
            let v: f64 = (*v).into();
            // Comparisons with NaN are false, so NaN samples leave the range unchanged.
            lo = if v < lo { v } else { lo };
            hi = if v > hi { v } else { hi };
        }
        (lo, hi)
    }

    /// Numbers the crossed x and y edges of plane `k` (mask `m`) from `*next` in scan order (x
    /// edges row by row, then y edges), writing `flag | number` into `xs`/`ys` at crossed edges
    /// only; with `vertices`, also pushes their index-space positions.
    #[allow(clippy::too_many_arguments)]
    fn number_xy(
        &self,
        k: usize,
        m: &[u8],
        flag: u32,
        next: &mut u32,
        xs: &mut [u32],
        ys: &mut [u32],
        mut vertices: Option<&mut Vec<[f64; 3]>>,
    ) {
        let (nx, ny, level) = (self.nx, self.ny, self.level);
        let base = k * nx * ny;
        for j in 0..ny {
            let row = j * nx;
            let xrow = &mut xs[j * (nx - 1)..(j + 1) * (nx - 1)];
            for_each_diff(&m[row..row + nx - 1], &m[row + 1..row + nx], |i| {
                xrow[i] = flag | *next;
                *next += 1;
                if let Some(v) = vertices.as_deref_mut() {
                    let (a, b) = (self.value(base + row + i), self.value(base + row + i + 1));
                    v.push([i as f64 + crossing(a, b, level), j as f64, k as f64]);
                }
            });
        }
        for j in 0..ny - 1 {
            let row = j * nx;
            let yrow = &mut ys[row..row + nx];
            for_each_diff(&m[row..row + nx], &m[row + nx..row + 2 * nx], |i| {
                yrow[i] = flag | *next;
                *next += 1;
                if let Some(v) = vertices.as_deref_mut() {
                    let (a, b) = (self.value(base + row + i), self.value(base + row + nx + i));
                    v.push([i as f64, j as f64 + crossing(a, b, level), k as f64]);
                }
            });
        }
    }

    /// Numbers the vertices slab `k` owns (plane `k`'s x and y edges, the z edges to plane
    /// `k + 1`, and for the last slab plane `k + 1`'s x and y edges) and pushes their
    /// index-space positions; numbers plane `k + 1`'s x and y edges in the next slab's order
    /// (flagged [`NEXT_PLANE`]) otherwise. Returns the positions and the next free number.
    fn number_edges(&self, k: usize, scratch: &mut Scratch) -> (Vec<[f64; 3]>, u32) {
        let (nx, level) = (self.nx, self.level);
        let nxy = nx * self.ny;
        let Scratch {
            m0, m1, xs, ys, zs, ..
        } = scratch;
        let [x0, x1] = xs;
        let [y0, y1] = ys;
        let mut vertices = Vec::new();
        let mut next = 0u32;
        self.number_xy(k, m0, 0, &mut next, x0, y0, Some(&mut vertices));
        let (base, up) = (k * nxy, (k + 1) * nxy);
        for_each_diff(m0, m1, |n| {
            zs[n] = next;
            next += 1;
            let (a, b) = (self.value(base + n), self.value(up + n));
            let t = crossing(a, b, level);
            vertices.push([(n % nx) as f64, (n / nx) as f64, k as f64 + t]);
        });
        if k + 2 == self.nz {
            self.number_xy(k + 1, m1, 0, &mut next, x1, y1, Some(&mut vertices));
        } else {
            let mut up_next = 0u32;
            self.number_xy(k + 1, m1, NEXT_PLANE, &mut up_next, x1, y1, None);
        }
        (vertices, next)
    }

    /// The asymptotic decider on the ambiguous faces `amb` (a bit per face) of the cell whose
    /// corner 0 is sample `n0`: a bit per face whose inside corners are joined.
    #[inline]
    fn face_decisions(&self, n0: usize, amb: u8, corner_offset: &[usize; 8]) -> usize {
        let mut bits = 0usize;
        for (face, q) in FACE_CORNERS.iter().enumerate() {
            if amb & (1 << face) == 0 {
                continue;
            }
            let [a, b, c, d] = q.map(|c| self.value(n0 + corner_offset[c as usize]) - self.level);
            // (a, c) and (b, d) are the diagonal pairs; the inside pair is positive.
            let (inside, outside) = if a > 0.0 {
                (a * c, b * d)
            } else {
                (b * d, a * c)
            };
            if inside > outside {
                bits |= 1 << face;
            }
        }
        bits
    }

    /// The extra vertex inside cell `(i, j, k)` (corner 0 at sample `n0`): the mean of the
    /// crossings on the edges `centre_edges` (a bit per edge of [`EDGES`]), index space.
    #[inline]
    fn centre_vertex(
        &self,
        [i, j, k]: [usize; 3],
        n0: usize,
        centre_edges: u16,
        corner_offset: &[usize; 8],
    ) -> [f64; 3] {
        let mut sum = [0.0; 3];
        let mut count = 0.0;
        for (e, &(axis, c)) in EDGES.iter().enumerate() {
            if centre_edges & (1 << e) == 0 {
                continue;
            }
            let d = c | (1 << axis);
            let (a, b) = (
                self.value(n0 + corner_offset[c as usize]),
                self.value(n0 + corner_offset[d as usize]),
            );
            let mut p = [
                (i + usize::from(c & 1)) as f64,
                (j + usize::from((c >> 1) & 1)) as f64,
                (k + usize::from(c >> 2)) as f64,
            ];
            p[axis as usize] += crossing(a, b, self.level);
            for (s, q) in sum.iter_mut().zip(p) {
                *s += q;
            }
            count += 1.0;
        }
        sum.map(|s| s / count)
    }

    /// Vertices and triangles of the cells between planes `k` and `k + 1`.
    fn slab(&self, k: usize, tables: &Tables, flip: bool, scratch: &mut Scratch) -> Slab {
        let (nx, ny) = (self.nx, self.ny);
        let nxy = nx * ny;
        self.mask(k, &mut scratch.m0);
        self.mask(k + 1, &mut scratch.m1);
        let mut range = self.range(k);
        if k + 2 == self.nz {
            let up_range = self.range(k + 1);
            range = (range.0.min(up_range.0), range.1.max(up_range.1));
        }
        let (mut vertices, mut next) = self.number_edges(k, scratch);
        let Scratch {
            m0,
            m1,
            xs,
            ys,
            zs,
            col,
        } = scratch;
        let mut out = Vec::new();
        let base = k * nxy;
        let corner_offset: [usize; 8] =
            std::array::from_fn(|c| (c & 1) + ((c >> 1) & 1) * nx + ((c >> 2) & 1) * nxy);
        for j in 0..ny - 1 {
            let (r0, r1) = (j * nx, j * nx + nx);
            // Inside bits of the four samples of each column x = i: corners 0, 2, 4, 6.
            let rows = m0[r0..r0 + nx]
                .iter()
                .zip(&m0[r1..r1 + nx])
                .zip(m1[r0..r0 + nx].iter().zip(&m1[r1..r1 + nx]));
            for (c, ((a, b), (d, e))) in col.iter_mut().zip(rows) {
                *c = a | b << 2 | d << 4 | e << 6;
            }
            let mut i = 0;
            while i < nx - 1 {
                // Skip runs of cells entirely inside or outside, eight at a time.
                if i + 9 <= nx {
                    let w = word(&col[i..i + 8]);
                    let c8 = col[i + 8];
                    if (w == 0 && c8 == 0) || (w == 0x5555_5555_5555_5555 && c8 == 0x55) {
                        i += 8;
                        continue;
                    }
                }
                let config = usize::from(col[i] | col[i + 1] << 1);
                if config == 0 || config == 255 {
                    i += 1;
                    continue;
                }
                let n0 = base + r0 + i;
                let amb = tables.ambiguous[config];
                let bits = if amb != 0 {
                    self.face_decisions(n0, amb, &corner_offset)
                } else {
                    0
                };
                let entry = config * 64 + bits;
                let tris = &tables.tris
                    [tables.offsets[entry] as usize..tables.offsets[entry + 1] as usize];
                let mut centre = NONE;
                let centre_edges = tables.centre[entry];
                if centre_edges != 0 {
                    centre = next;
                    next += 1;
                    vertices.push(self.centre_vertex([i, j, k], n0, centre_edges, &corner_offset));
                }
                for tri in tris {
                    let v = tri.map(|e| {
                        if e == CENTRE {
                            return centre;
                        }
                        let (axis, c) = EDGES[e as usize];
                        let (cx, cy, cz) = (
                            usize::from(c & 1),
                            usize::from((c >> 1) & 1),
                            usize::from(c >> 2),
                        );
                        match axis {
                            0 => xs[cz][(j + cy) * (nx - 1) + i],
                            1 => ys[cz][j * nx + i + cx],
                            _ => zs[(j + cy) * nx + i + cx],
                        }
                    });
                    // The table only names crossed edges, whose numbers this slab has written.
                    out.push(if flip { [v[0], v[2], v[1]] } else { v });
                }
                i += 1;
            }
        }
        Slab {
            vertices,
            triangles: out,
            range,
        }
    }
}
/// Drops triangles with two coincident corners and merges those corners (the coincident
/// vertices come from samples exactly at the level, and the same index-space point always maps
/// to the same world point); then drops the vertices no triangle uses.
fn remove_degenerate(
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let p = |v: u32| positions[v as usize];
    let degenerate: Vec<[u32; 3]> = triangles
        .par_iter()
        .filter(|t| p(t[0]) == p(t[1]) || p(t[1]) == p(t[2]) || p(t[2]) == p(t[0]))
        .copied()
        .collect();
    if degenerate.is_empty() {
        return (positions, triangles);
    }
    // Union-find over the coincident corners of degenerate triangles (few vertices).
    let mut parent: Vec<u32> = (0..positions.len() as u32).collect();
    fn find(parent: &mut [u32], mut v: u32) -> u32 {
        while parent[v as usize] != v {
            let up = parent[parent[v as usize] as usize];
            parent[v as usize] = up;
            v = up;
        }
        v
    }
    for t in &degenerate {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            if p(a) == p(b) {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                if ra != rb {
                    parent[ra.max(rb) as usize] = ra.min(rb);
                }
            }
        }
    }
    for v in degenerate.iter().flatten() {
        let r = find(&mut parent, *v);
        parent[*v as usize] = r;
    }
    let parent = &parent;
    let kept: Vec<[u32; 3]> = triangles
        .par_iter()
        .filter_map(|t| {
            let r = t.map(|v| parent[v as usize]);
            (r[0] != r[1] && r[1] != r[2] && r[2] != r[0]).then_some(r)
        })
        .collect();
    let mut used = vec![false; positions.len()];
    for t in &kept {
        for &v in t {
            used[v as usize] = true;
        }
    }
    let mut new_index = vec![NONE; positions.len()];
    let mut new_positions = Vec::with_capacity(positions.len());
    for (v, &u) in used.iter().enumerate() {
        if u {
            new_index[v] = new_positions.len() as u32;
            new_positions.push(positions[v]);
        }
    }
    let new_index = &new_index;
    let kept = kept
        .into_par_iter()
        .map(|t| t.map(|v| new_index[v as usize]))
        .collect();
    (new_positions, kept)
}

/// Cube corner `c` is at `(c & 1, (c >> 1) & 1, c >> 2)`. Edge `e` is `(axis, lower corner)`:
/// it joins the corner to the corner one step further along `axis`.
const EDGES: [(u8, u8); 12] = [
    (0, 0),
    (0, 2),
    (0, 4),
    (0, 6),
    (1, 0),
    (1, 1),
    (1, 4),
    (1, 5),
    (2, 0),
    (2, 1),
    (2, 2),
    (2, 3),
];

/// Corners of face `2·axis + side` in cyclic order (so `(0, 2)` and `(1, 3)` are diagonals).
const FACE_CORNERS: [[u8; 4]; 6] = {
    let mut out = [[0u8; 4]; 6];
    let mut face = 0;
    while face < 6 {
        let axis = face / 2;
        let side = (face % 2) as u8;
        let (u, v) = match axis {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        let s = side << axis;
        out[face] = [s, s | (1 << u), s | (1 << u) | (1 << v), s | (1 << v)];
        face += 1;
    }
    out
};

/// Pseudo-edge naming a cell's extra vertex (inside the cell) in the triangle table.
const CENTRE: u8 = 12;

/// Triangles (as edge triples) for every cell configuration and face decision.
struct Tables {
    /// Entry `config · 64 + bits` is `tris[offsets[entry]..offsets[entry + 1]]`, where bit `f`
    /// of `bits` says whether the inside corners of ambiguous face `f` are joined.
    offsets: Vec<u32>,
    tris: Vec<[u8; 3]>,
    /// Per entry: the edges whose crossings average to the cell's extra vertex [`CENTRE`]
    /// (0 when the entry has none).
    centre: Vec<u16>,
    /// Bit `f` set when face `f` is ambiguous for the configuration.
    ambiguous: [u8; 256],
}

fn tables() -> &'static Tables {
    static TABLES: OnceLock<Tables> = OnceLock::new();
    TABLES.get_or_init(build_tables)
}

fn corner_pos(c: u8) -> [f64; 3] {
    [f64::from(c & 1), f64::from((c >> 1) & 1), f64::from(c >> 2)]
}

/// Index of the edge joining corners `a` and `b` (which differ in one bit).
fn edge_between(a: u8, b: u8) -> u8 {
    let lo = a.min(b);
    let axis = (a ^ b).trailing_zeros() as u8;
    let mut found = 0;
    for (e, &(ax, c)) in EDGES.iter().enumerate() {
        if ax == axis && c == lo {
            found = e as u8;
        }
    }
    found
}

fn face_ambiguous(config: usize, q: &[u8; 4]) -> bool {
    let ins = q.map(|c| config & (1 << c) != 0);
    ins[0] == ins[2] && ins[1] == ins[3] && ins[0] != ins[1]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The loops of crossed edges for one configuration and set of face decisions, each oriented
/// so that its fan triangulation faces outwards. Shared with the tests.
fn cell_loops(config: usize, bits: usize) -> Vec<Vec<u8>> {
    let inside = |c: u8| config & (1 << c) != 0;
    let edge_mid = |e: u8| {
        let (axis, c) = EDGES[e as usize];
        let mut p = corner_pos(c);
        p[axis as usize] += 0.5;
        p
    };
    let mut next = [u8::MAX; 12];
    for (face, q) in FACE_CORNERS.iter().enumerate() {
        let axis = face / 2;
        let mut normal = [0.0; 3];
        normal[axis] = if face % 2 == 1 { 1.0 } else { -1.0 };
        // Face edges: edge m joins q[m] and q[m + 1].
        let face_edges: [u8; 4] = std::array::from_fn(|m| edge_between(q[m], q[(m + 1) % 4]));
        let crossed: Vec<usize> = (0..4)
            .filter(|&m| inside(q[m]) != inside(q[(m + 1) % 4]))
            .collect();
        let pairs: Vec<(usize, usize)> = match crossed.len() {
            2 => vec![(crossed[0], crossed[1])],
            4 => {
                // The segments cut off corners q[1], q[3] (edges (0,1), (2,3)) or q[0], q[2]
                // (edges (3,0), (1,2)).
                let joined = bits & (1 << face) != 0;
                let cut_odd = inside(q[1]) != joined;
                if cut_odd {
                    vec![(0, 1), (2, 3)]
                } else {
                    vec![(3, 0), (1, 2)]
                }
            }
            _ => vec![],
        };
        for (ma, mb) in pairs {
            let (ea, eb) = (face_edges[ma], face_edges[mb]);
            let (pa, pb) = (edge_mid(ea), edge_mid(eb));
            // The inside end of edge a lies on the inside side of the segment.
            let qin = if inside(q[ma]) {
                q[ma]
            } else {
                q[(ma + 1) % 4]
            };
            let side = dot(cross(sub(pb, pa), normal), sub(corner_pos(qin), pa));
            if side > 0.0 {
                next[ea as usize] = eb;
            } else {
                next[eb as usize] = ea;
            }
        }
    }
    let mut seen = [false; 12];
    let mut loops = Vec::new();
    for start in 0..12u8 {
        if seen[start as usize] || next[start as usize] == u8::MAX {
            continue;
        }
        let mut lp = vec![start];
        seen[start as usize] = true;
        let mut e = next[start as usize];
        while e != start && e != u8::MAX && !seen[e as usize] {
            seen[e as usize] = true;
            lp.push(e);
            e = next[e as usize];
        }
        loops.push(lp);
    }
    loops
}

/// True when cube edges `a` and `b` lie on a common face of the cube.
fn share_face(a: u8, b: u8) -> bool {
    FACE_CORNERS.iter().any(|q| {
        let on = |e: u8| (0..4).any(|m| edge_between(q[m], q[(m + 1) % 4]) == e);
        on(a) && on(b)
    })
}

/// The first loop position from which a triangle fan draws no chord across a cube face (a
/// diagonal between two crossings on one face would be drawn by the neighbouring cell as well,
/// putting four triangles on one edge); `None` when there is none, and the loop is fanned
/// around a vertex inside the cell instead (Lewiner's extra vertex).
fn fan_apex(lp: &[u8]) -> Option<usize> {
    let n = lp.len();
    (0..n).find(|&a| (2..n.saturating_sub(1)).all(|m| !share_face(lp[a], lp[(a + m) % n])))
}

fn build_tables() -> Tables {
    let mut ambiguous = [0u8; 256];
    for (config, a) in ambiguous.iter_mut().enumerate() {
        for (face, q) in FACE_CORNERS.iter().enumerate() {
            if face_ambiguous(config, q) {
                *a |= 1 << face;
            }
        }
    }
    let mut offsets = Vec::with_capacity(256 * 64 + 1);
    let mut tris = Vec::new();
    let mut centre = Vec::with_capacity(256 * 64);
    for (config, &amb) in ambiguous.iter().enumerate() {
        for bits in 0..64 {
            offsets.push(tris.len() as u32);
            if bits & !usize::from(amb) != 0 {
                centre.push(0);
                continue; // never looked up
            }
            let mut centre_edges = 0u16;
            for lp in cell_loops(config, bits) {
                let n = lp.len();
                if let Some(a) = fan_apex(&lp) {
                    for m in 1..n.saturating_sub(1) {
                        tris.push([lp[a], lp[(a + m) % n], lp[(a + m + 1) % n]]);
                    }
                } else {
                    // At most one such loop per cell: it uses at least 8 of the 12 edges.
                    for m in 0..n {
                        tris.push([CENTRE, lp[m], lp[(m + 1) % n]]);
                        centre_edges |= 1 << lp[m];
                    }
                }
            }
            centre.push(centre_edges);
        }
    }
    offsets.push(tris.len() as u32);
    Tables {
        offsets,
        tris,
        centre,
        ambiguous,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn every_loop_closes_and_uses_each_crossed_edge_once() {
        let t = tables();
        for config in 0..256usize {
            let crossed: Vec<u8> = (0..12u8)
                .filter(|&e| {
                    let (axis, c) = EDGES[e as usize];
                    let d = c | (1 << axis);
                    (config >> c & 1) != (config >> d & 1)
                })
                .collect();
            for bits in 0..64usize {
                if bits & !usize::from(t.ambiguous[config]) != 0 {
                    continue;
                }
                let loops = cell_loops(config, bits);
                let mut all: Vec<u8> = loops.iter().flatten().copied().collect();
                all.sort_unstable();
                assert_eq!(all, crossed, "config {config} bits {bits}");
                for lp in &loops {
                    assert!(lp.len() >= 3, "config {config} bits {bits}: {lp:?}");
                }
            }
        }
        // Classic counts: one corner inside gives one triangle; case 0 and 255 give none.
        let n = |e: usize| t.offsets[e + 1] - t.offsets[e];
        assert_eq!(n(0), 0);
        assert_eq!(n(255 * 64), 0);
        assert_eq!(n(64), 1);
        assert_eq!(n(3 * 64), 2);
    }

    #[test]
    fn only_long_loops_need_a_centre_vertex() {
        let t = tables();
        let mut with_centre = 0;
        for entry in 0..256 * 64 {
            let edges = t.centre[entry];
            if edges != 0 {
                with_centre += 1;
                assert!(edges.count_ones() >= 8, "entry {entry}");
            }
        }
        assert!(with_centre > 0);
    }

    #[test]
    fn faces_are_cyclic() {
        for q in FACE_CORNERS {
            for m in 0..4 {
                let (a, b) = (q[m], q[(m + 1) % 4]);
                assert_eq!((a ^ b).count_ones(), 1, "{q:?}");
            }
        }
    }
}
