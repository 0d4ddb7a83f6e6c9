//! The discrete Long Element Method, solved exactly with one sparse Cholesky factorization.
//!
//! Multiplying eq. (2) by `A_i` gives `K ΔL + ΔP a = f`, with the symmetric positive definite
//! `K = diag(E A_i / L_i) + k·Lap` (`Lap` the graph Laplacian of the neighbour relation), `a`
//! the vector of areas and `f` zero except at pressed elements, where it is the load the tool
//! puts on the element. With `g_s = K⁻¹ e_s` (one column per pressed element) and
//! `w = K⁻¹ a` (once per factorization):
//!
//! ```text
//! ΔL = Σ_s F_s g_s − ΔP w
//! Σ_t g_t[s] F_t − ΔP w_s = y_s          for each pressed element s     (4)
//! Σ_t w_t F_t − ΔP (a·w) = 0                                            (5), using a·g_t = w_t
//! ```
//!
//! an (m+1)×(m+1) dense system for m pressed elements (m×m with `ΔP = 0` when the tissue is
//! not incompressible). Columns `g_s` are kept in a small most-recently-used cache, so a tool
//! that stays on, or returns to, an element costs no new triangular solve.
//!
//! Pinned elements (`ΔL = 0`, e.g. tissue fixed to bone) are removed from the unknowns before
//! factoring.

use crate::profile::LemMaterial;
use clem_geom::{DVec3, TriMesh};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::prelude::Solve;
use faer::sparse::linalg::cholesky::{LltRef, SymbolicCholesky, factorize_symbolic_cholesky};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, Mat, MatMut, Par, Side};
use std::collections::VecDeque;
use thiserror::Error;

/// Default number of `K⁻¹ e_s` columns the solver keeps.
pub const DEFAULT_CACHE_COLUMNS: usize = 32;

/// Why a LEM model or a contact was refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LemError {
    /// A material or geometric value is not positive and finite.
    #[error("{name} must be positive and finite, got {value}")]
    BadValue {
        /// What the value is.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// Grid or mesh with no elements.
    #[error("the LEM model has no elements")]
    Empty,
    /// Per-element arrays of different lengths.
    #[error("{name} has {got} entries for {expected} elements")]
    LengthMismatch {
        /// Which array.
        name: &'static str,
        /// Number of elements.
        expected: usize,
        /// Number of entries given.
        got: usize,
    },
    /// A pressed or pinned element does not exist.
    #[error("element {element} does not exist (the model has {elements} elements)")]
    NoSuchElement {
        /// The index given.
        element: usize,
        /// Number of elements.
        elements: usize,
    },
    /// A pressed element is pinned.
    #[error("element {0} is pinned and cannot be pressed")]
    PressedPinned(usize),
    /// The same element pressed twice in one contact set.
    #[error("element {0} is pressed twice")]
    PressedTwice(usize),
    /// A prescribed elongation is NaN or infinite.
    #[error("the displacement of element {element} must be finite, got {value}")]
    NonFiniteDisplacement {
        /// The element.
        element: usize,
        /// The value given.
        value: f64,
    },
    /// The sparse factorization failed (e.g. an element with zero area and no neighbours).
    #[error("the stiffness matrix could not be factored: {0}")]
    Factorization(String),
    /// The contact system is singular (e.g. incompressible tissue with every element pressed).
    #[error("the contact system is singular: {0}")]
    Singular(&'static str),
}

/// Geometry of a set of long elements: top areas, rest lengths, neighbour pairs, and where each
/// element sits on the surface with its outward direction (for writing a deformed shape).
#[derive(Debug, Clone, PartialEq)]
pub struct LemTopology {
    areas_mm2: Vec<f64>,
    lengths_mm: Vec<f64>,
    edges: Vec<(u32, u32)>,
    positions_mm: Vec<DVec3>,
    outward: Vec<DVec3>,
}

impl LemTopology {
    /// A rectangular `nx × ny` grid at spacing `h`: element `(i, j)` has index `j·nx + i`, sits at
    /// `(i·h, j·h, 0)`, has area `h²`, rest length `length_mm` and its 4-neighbours.
    pub fn grid(nx: usize, ny: usize, spacing_mm: f64, length_mm: f64) -> Result<Self, LemError> {
        positive("spacing", spacing_mm)?;
        positive("length", length_mm)?;
        let n = nx
            .checked_mul(ny)
            .filter(|&n| n > 0 && n <= u32::MAX as usize);
        let n = n.ok_or(LemError::Empty)?;
        let mut edges = Vec::with_capacity(2 * n);
        let mut positions_mm = Vec::with_capacity(n);
        for j in 0..ny {
            for i in 0..nx {
                // Fits in u32: n was checked above.
                let e = (j * nx + i) as u32;
                if i + 1 < nx {
                    edges.push((e, e + 1));
                }
                if j + 1 < ny {
                    edges.push((e, e + nx as u32));
                }
                positions_mm.push(DVec3::new(
                    i as f64 * spacing_mm,
                    j as f64 * spacing_mm,
                    0.0,
                ));
            }
        }
        Ok(Self {
            areas_mm2: vec![spacing_mm * spacing_mm; n],
            lengths_mm: vec![length_mm; n],
            edges,
            positions_mm,
            outward: vec![DVec3::Z; n],
        })
    }

    /// One element per vertex of a surface mesh: area = the vertex's barycentric area,
    /// neighbours = mesh edges, rest length `length_mm` for all, elongation along the vertex
    /// normal (an element extends inwards from the surface; a positive ΔL moves the surface
    /// point outwards). See [`LemTopology::with_lengths`] for per-vertex lengths.
    pub fn from_mesh(mesh: &TriMesh, length_mm: f64) -> Result<Self, LemError> {
        positive("length", length_mm)?;
        if mesh.vertex_count() == 0 {
            return Err(LemError::Empty);
        }
        Ok(Self {
            areas_mm2: mesh.vertex_areas_mm2(),
            lengths_mm: vec![length_mm; mesh.vertex_count()],
            edges: mesh.adjacency().edges().collect(),
            positions_mm: mesh.positions().to_vec(),
            outward: mesh.vertex_normals(),
        })
    }

    /// Replaces the rest lengths with one value per element (mm).
    pub fn with_lengths(mut self, lengths_mm: Vec<f64>) -> Result<Self, LemError> {
        if lengths_mm.len() != self.len() {
            return Err(LemError::LengthMismatch {
                name: "lengths",
                expected: self.len(),
                got: lengths_mm.len(),
            });
        }
        for &l in &lengths_mm {
            positive("length", l)?;
        }
        self.lengths_mm = lengths_mm;
        Ok(self)
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.areas_mm2.len()
    }

    /// True when there are no elements (never, for a validated topology).
    pub fn is_empty(&self) -> bool {
        self.areas_mm2.is_empty()
    }

    /// Top areas `A_i`, mm².
    pub fn areas_mm2(&self) -> &[f64] {
        &self.areas_mm2
    }

    /// Rest lengths `L_i`, mm.
    pub fn lengths_mm(&self) -> &[f64] {
        &self.lengths_mm
    }

    /// Neighbour pairs, each once.
    pub fn edges(&self) -> &[(u32, u32)] {
        &self.edges
    }

    /// Element positions on the surface, mm.
    pub fn positions_mm(&self) -> &[DVec3] {
        &self.positions_mm
    }

    /// The surface after elongations `dl_mm`: `x_i + ΔL_i n_i` with `n_i` the outward unit
    /// direction, mm.
    pub fn displaced_positions(&self, dl_mm: &[f64]) -> Vec<DVec3> {
        self.positions_mm
            .iter()
            .zip(&self.outward)
            .zip(dl_mm)
            .map(|((&x, &n), &dl)| x + dl * n)
            .collect()
    }
}

fn positive(name: &'static str, value: f64) -> Result<f64, LemError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(LemError::BadValue { name, value })
    }
}

/// A prescribed elongation of one element (the tool holds it there).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Press {
    /// Element index.
    pub element: usize,
    /// Prescribed `ΔL`, mm; negative presses the element into the tissue.
    pub dl_mm: f64,
}

impl Press {
    /// Presses `element` into the tissue by `depth_mm` (so `ΔL = −depth`).
    pub fn depth(element: usize, depth_mm: f64) -> Self {
        Self {
            element,
            dl_mm: -depth_mm,
        }
    }
}

/// The state of every element for a set of presses.
#[derive(Debug, Clone, PartialEq)]
pub struct LemSolution {
    /// `ΔL_i` for every element (0 for pinned ones), mm.
    pub dl_mm: Vec<f64>,
    /// `ΔP = P_atm − P_fluid`, N/mm² (0 without incompressibility).
    pub delta_p: f64,
    /// For each press, in order: the force the tool applies, positive when it pushes the
    /// element into the tissue, N.
    pub forces_n: Vec<f64>,
}

impl LemSolution {
    /// `Σ A_i ΔL_i`, mm³: zero for incompressible tissue.
    pub fn volume_change_mm3(&self, topology: &LemTopology) -> f64 {
        topology
            .areas_mm2
            .iter()
            .zip(&self.dl_mm)
            .map(|(a, d)| a * d)
            .sum()
    }
}

/// Most-recently-used cache of `K⁻¹ e_s` columns, keyed by free-element index.
#[derive(Debug, Clone)]
struct ColumnCache {
    capacity: usize,
    columns: VecDeque<(u32, Vec<f64>)>,
}

/// A LEM model with its stiffness matrix factored, ready to answer contacts.
pub struct LemSolver {
    topology: LemTopology,
    material: LemMaterial,
    /// Full element index → free index (`u32::MAX` when pinned).
    free_of: Vec<u32>,
    /// Free index → full element index.
    element_of: Vec<u32>,
    /// Fill-reducing ordering and structure of the factor (computed once).
    symbolic: SymbolicCholesky<usize>,
    /// Numerical values of the Cholesky factor L.
    factor_values: Vec<f64>,
    /// Scratch for one triangular solve, allocated once.
    solve_scratch: MemBuffer,
    /// `w = K⁻¹ a` over the free elements.
    area_response: Vec<f64>,
    /// `a·w`, mm⁵/N, used by eq. (5).
    a_dot_w: f64,
    cache: ColumnCache,
    solves: u64,
}

impl std::fmt::Debug for LemSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LemSolver")
            .field("elements", &self.topology.len())
            .field("free", &self.element_of.len())
            .field("material", &self.material)
            .field("factor_nonzeros", &self.factor_values.len())
            .field("cached_columns", &self.cache.columns.len())
            .field("solves", &self.solves)
            .finish()
    }
}

const PINNED: u32 = u32::MAX;

/// Factorization and solves run on the calling thread: on a workstation the other cores
/// belong to the haptic servo loop and the renderer, and for one right-hand side faer's
/// parallel solve was slower than the sequential one on 2 cores (5.0 vs 9.2 ms at 40k
/// elements).
const PAR: Par = Par::Seq;

impl LemSolver {
    /// Assembles `K` for `topology` and `material` (E and k; the rest lengths come from the
    /// topology, `material.length_mm` is not used), with `pinned` elements held at `ΔL = 0`,
    /// and factors it.
    pub fn new(
        topology: LemTopology,
        material: LemMaterial,
        pinned: &[usize],
    ) -> Result<Self, LemError> {
        let n = topology.len();
        if n == 0 {
            return Err(LemError::Empty);
        }
        let mut free_of = vec![0u32; n];
        for &p in pinned {
            if p >= n {
                return Err(LemError::NoSuchElement {
                    element: p,
                    elements: n,
                });
            }
            free_of[p] = PINNED;
        }
        let mut element_of = Vec::with_capacity(n);
        for (e, f) in free_of.iter_mut().enumerate() {
            if *f != PINNED {
                *f = element_of.len() as u32;
                // Fits in u32: topologies hold at most u32::MAX elements.
                element_of.push(e as u32);
            }
        }
        if element_of.is_empty() {
            return Err(LemError::Empty);
        }
        let matrix = assemble(&topology, &material, &free_of, element_of.len())?;
        let symbolic = factorize_symbolic_cholesky(
            matrix.symbolic(),
            Side::Lower,
            Default::default(),
            Default::default(),
        )
        .map_err(|e| LemError::Factorization(format!("{e:?}")))?;
        let factor_values = factor(&symbolic, &matrix)?;
        let solve_scratch = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, PAR))
            .map_err(|e| LemError::Factorization(format!("{e:?}")))?;
        let mut solver = Self {
            topology,
            material,
            free_of,
            element_of,
            symbolic,
            factor_values,
            solve_scratch,
            area_response: Vec::new(),
            a_dot_w: 0.0,
            cache: ColumnCache {
                capacity: DEFAULT_CACHE_COLUMNS,
                columns: VecDeque::new(),
            },
            solves: 0,
        };
        solver.update_area_response();
        Ok(solver)
    }

    /// The element geometry.
    pub fn topology(&self) -> &LemTopology {
        &self.topology
    }

    /// The material in use.
    pub fn material(&self) -> &LemMaterial {
        &self.material
    }

    /// Number of triangular solves (`K x = b`) performed so far: the cost counter that the
    /// column cache keeps down.
    pub fn solves_performed(&self) -> u64 {
        self.solves
    }

    /// Sets how many `K⁻¹ e_s` columns are kept (at least 1).
    pub fn set_cache_columns(&mut self, columns: usize) {
        self.cache.capacity = columns.max(1);
        self.cache.columns.truncate(self.cache.capacity);
    }

    /// New material values (E, k): `K` is re-assembled and refactored numerically, reusing the
    /// symbolic analysis (the sparsity pattern does not change). The column cache is cleared.
    pub fn set_material(&mut self, material: LemMaterial) -> Result<(), LemError> {
        let matrix = assemble(
            &self.topology,
            &material,
            &self.free_of,
            self.element_of.len(),
        )?;
        self.factor_values = factor(&self.symbolic, &matrix)?;
        self.material = material;
        self.cache.columns.clear();
        self.update_area_response();
        Ok(())
    }

    /// Solves for the prescribed presses (each element at most once). With `incompressible`,
    /// the fluid pressure `ΔP` is an unknown and `Σ A_i ΔL_i = 0` holds; without, `ΔP = 0`.
    pub fn solve(
        &mut self,
        presses: &[Press],
        incompressible: bool,
    ) -> Result<LemSolution, LemError> {
        // A contact of more elements than the cache holds grows it for this solve only, so a
        // wide indenter does not leave hundreds of columns of N values behind.
        let limit = self.cache.capacity;
        let result = self.solve_with_cache(presses, incompressible);
        self.cache.capacity = limit;
        self.cache.columns.truncate(limit);
        result
    }

    fn solve_with_cache(
        &mut self,
        presses: &[Press],
        incompressible: bool,
    ) -> Result<LemSolution, LemError> {
        let n = self.topology.len();
        let mut free_presses = Vec::with_capacity(presses.len());
        for (k, p) in presses.iter().enumerate() {
            if p.element >= n {
                return Err(LemError::NoSuchElement {
                    element: p.element,
                    elements: n,
                });
            }
            if !p.dl_mm.is_finite() {
                return Err(LemError::NonFiniteDisplacement {
                    element: p.element,
                    value: p.dl_mm,
                });
            }
            if self.free_of[p.element] == PINNED {
                return Err(LemError::PressedPinned(p.element));
            }
            if presses[..k].iter().any(|q| q.element == p.element) {
                return Err(LemError::PressedTwice(p.element));
            }
            free_presses.push(self.free_of[p.element]);
        }
        let m = presses.len();
        if incompressible && m == self.element_of.len() {
            return Err(LemError::Singular(
                "every free element is pressed: none is left to take up the volume",
            ));
        }
        // All m columns must be cached at once: each ensured column becomes the most recent,
        // so with capacity ≥ m none of this contact's columns is evicted by another.
        self.cache.capacity = self.cache.capacity.max(m);
        for &f in &free_presses {
            self.ensure_column(f);
        }
        let mut columns = Vec::with_capacity(m);
        for &f in &free_presses {
            columns.push(
                self.cached_column(f)
                    .ok_or(LemError::Singular("internal: a column left the cache"))?,
            );
        }
        let col = |k: usize| columns[k];
        let size = if incompressible { m + 1 } else { m };
        let w = &self.area_response;
        let system = Mat::<f64>::from_fn(size, size, |row, c| match (row < m, c < m) {
            (true, true) => col(c)[free_presses[row] as usize],
            (true, false) => -w[free_presses[row] as usize],
            (false, true) => w[free_presses[c] as usize],
            (false, false) => -self.a_dot_w,
        });
        let rhs = Mat::<f64>::from_fn(
            size,
            1,
            |row, _| if row < m { presses[row].dl_mm } else { 0.0 },
        );
        let x = system.partial_piv_lu().solve(&rhs);
        let unknowns: Vec<f64> = (0..size).map(|i| x[(i, 0)]).collect();
        if unknowns.iter().any(|v| !v.is_finite()) {
            return Err(LemError::Singular(
                "the pressed elements' equations are dependent",
            ));
        }
        let delta_p = if incompressible { unknowns[m] } else { 0.0 };
        let mut dl_free: Vec<f64> = w.iter().map(|&wi| -delta_p * wi).collect();
        for (&f, g) in unknowns.iter().zip(&columns) {
            for (d, &g) in dl_free.iter_mut().zip(g.iter()) {
                *d += f * g;
            }
        }
        let mut dl_mm = vec![0.0; n];
        for (f, &e) in self.element_of.iter().enumerate() {
            dl_mm[e as usize] = dl_free[f];
        }
        // The prescribed values hold exactly, not only to round-off.
        for p in presses {
            dl_mm[p.element] = p.dl_mm;
        }
        Ok(LemSolution {
            dl_mm,
            delta_p,
            forces_n: unknowns[..m].iter().map(|f| -f).collect(),
        })
    }

    /// Number of stored nonzeros of the Cholesky factor L (its fill).
    pub fn factor_nonzeros(&self) -> usize {
        self.factor_values.len()
    }

    /// Solves `K x = b` over the free elements, in place.
    fn solve_in_place(&mut self, rhs: &mut [f64]) {
        let len = rhs.len();
        LltRef::new(&self.symbolic, &self.factor_values).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, len, 1),
            PAR,
            MemStack::new(&mut self.solve_scratch),
        );
        self.solves += 1;
    }

    /// Makes `K⁻¹ e_f` the most recently used cache entry, computing it on a miss.
    fn ensure_column(&mut self, free: u32) {
        if let Some(pos) = self.cache.columns.iter().position(|(f, _)| *f == free) {
            if let Some(entry) = self.cache.columns.remove(pos) {
                self.cache.columns.push_front(entry);
            }
            return;
        }
        let nf = self.element_of.len();
        let mut g = if self.cache.columns.len() >= self.cache.capacity {
            // Reuse the least recently used column's allocation.
            self.cache
                .columns
                .pop_back()
                .map(|(_, v)| v)
                .unwrap_or_default()
        } else {
            Vec::with_capacity(nf)
        };
        g.clear();
        g.resize(nf, 0.0);
        g[free as usize] = 1.0;
        self.solve_in_place(&mut g);
        self.cache.columns.push_front((free, g));
    }

    /// The cached column `K⁻¹ e_f`; call [`Self::ensure_column`] first.
    fn cached_column(&self, free: u32) -> Option<&[f64]> {
        self.cache
            .columns
            .iter()
            .find(|(f, _)| *f == free)
            .map(|(_, g)| g.as_slice())
    }

    fn update_area_response(&mut self) {
        let mut w: Vec<f64> = self
            .element_of
            .iter()
            .map(|&e| self.topology.areas_mm2[e as usize])
            .collect();
        self.solve_in_place(&mut w);
        self.a_dot_w = self
            .element_of
            .iter()
            .zip(&w)
            .map(|(&e, wi)| self.topology.areas_mm2[e as usize] * wi)
            .sum();
        self.area_response = w;
    }
}

/// Lower triangle of `K = diag(E A_i / L_i) + k·Lap` over the free elements.
fn assemble(
    topology: &LemTopology,
    material: &LemMaterial,
    free_of: &[u32],
    free_count: usize,
) -> Result<SparseColMat<usize, f64>, LemError> {
    let e = positive("young", material.young_mpa)?;
    let k = positive("tension", material.tension_n_per_mm)?;
    let mut diagonal: Vec<f64> = (0..topology.len())
        .map(|i| e * topology.areas_mm2[i] / topology.lengths_mm[i])
        .collect();
    let mut triplets = Vec::with_capacity(free_count + topology.edges.len());
    for &(a, b) in &topology.edges {
        let (a, b) = (a as usize, b as usize);
        diagonal[a] += k;
        diagonal[b] += k;
        let (fa, fb) = (free_of[a], free_of[b]);
        if fa != PINNED && fb != PINNED {
            triplets.push(Triplet::new(fa.max(fb) as usize, fa.min(fb) as usize, -k));
        }
    }
    for (i, &f) in free_of.iter().enumerate() {
        if f != PINNED {
            triplets.push(Triplet::new(f as usize, f as usize, diagonal[i]));
        }
    }
    SparseColMat::try_new_from_triplets(free_count, free_count, &triplets)
        .map_err(|e| LemError::Factorization(format!("{e:?}")))
}

/// The numerical Cholesky factor of `matrix` (lower triangle given) for its symbolic analysis.
fn factor(
    symbolic: &SymbolicCholesky<usize>,
    matrix: &SparseColMat<usize, f64>,
) -> Result<Vec<f64>, LemError> {
    let fail = |e: String| LemError::Factorization(e);
    let mut values = Vec::new();
    values
        .try_reserve_exact(symbolic.len_val())
        .map_err(|e| fail(format!("{e}")))?;
    values.resize(symbolic.len_val(), 0.0);
    let mut scratch =
        MemBuffer::try_new(symbolic.factorize_numeric_llt_scratch::<f64>(PAR, Default::default()))
            .map_err(|e| fail(format!("{e:?}")))?;
    symbolic
        .factorize_numeric_llt(
            &mut values,
            matrix.as_ref(),
            Side::Lower,
            Default::default(),
            PAR,
            MemStack::new(&mut scratch),
            Default::default(),
        )
        .map_err(|e| fail(format!("{e:?}")))?;
    Ok(values)
}
