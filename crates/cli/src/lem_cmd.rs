//! `clem lem`: the discrete Long Element Method on a grid or a mesh.

use crate::parse;
use anyhow::{Context, Result, bail};
use clap::Args;
use clem_io::{MeshFormat, read_mesh, write_mesh};
use clem_model::{LemMaterial, LemSolution, LemSolver, LemTopology, Press};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Arguments of `clem lem`. Either a grid (`--nx --ny --spacing --press`) or a mesh
/// (`--mesh --press-vertex --out`).
#[derive(Debug, Args)]
pub struct LemArgs {
    /// Grid: elements along x.
    #[arg(long, conflicts_with_all = ["mesh", "press_vertex"])]
    nx: Option<usize>,
    /// Grid: elements along y.
    #[arg(long)]
    ny: Option<usize>,
    /// Grid: element spacing h (element area h²), mm.
    #[arg(long, value_parser = parse::positive)]
    spacing: Option<f64>,
    /// Grid: the pressed element, I,J (element (i, j) sits at x = i·h, y = j·h).
    #[arg(long, value_parser = parse::pair)]
    press: Option<(usize, usize)>,
    /// Grid: press every element within this distance of --press as well, all to the same
    /// depth (a rigid flat-ended indenter such as a fingertip), mm.
    #[arg(long, value_parser = parse::positive, conflicts_with = "mesh")]
    press_radius: Option<f64>,
    /// Grid: also write the radial profile, CSV `r_mm,displacement_mm` for every element
    /// (r from the pressed element), ready for `clem fit --profile`.
    #[arg(long, conflicts_with = "mesh")]
    profile_out: Option<PathBuf>,
    /// Mesh: the surface mesh (OBJ, PLY, STL); one element per vertex.
    #[arg(long)]
    mesh: Option<PathBuf>,
    /// Mesh: the pressed vertex.
    #[arg(long)]
    press_vertex: Option<usize>,
    /// Young's modulus E, N/mm² (MPa).
    #[arg(long, value_parser = parse::positive)]
    young: f64,
    /// Rest length L0 of the long elements, mm.
    #[arg(long, value_parser = parse::positive)]
    length: f64,
    /// Surface tension k, N/mm.
    #[arg(long, value_parser = parse::positive)]
    tension: f64,
    /// How far the pressed element is pushed into the tissue, mm (ΔL = -depth).
    #[arg(long, value_parser = parse::finite, allow_hyphen_values = true)]
    depth: f64,
    /// Keep the tissue volume (eq. 5) with the fluid pressure ΔP as an unknown.
    #[arg(long)]
    incompressible: bool,
    /// Grid: CSV `i,j,x_mm,y_mm,dl_mm`; mesh: the deformed mesh (format from the extension).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// Runs `clem lem`.
pub fn run(args: &LemArgs) -> Result<()> {
    let material = LemMaterial {
        young_mpa: args.young,
        length_mm: args.length,
        tension_n_per_mm: args.tension,
    };
    if let Some(mesh_path) = &args.mesh {
        return run_mesh(args, mesh_path, material);
    }
    let (Some(nx), Some(ny), Some(h), Some((i, j))) = (args.nx, args.ny, args.spacing, args.press)
    else {
        bail!(
            "clem lem needs either --nx, --ny, --spacing and --press I,J (a grid) or --mesh and --press-vertex (a mesh)"
        );
    };
    if i >= nx || j >= ny {
        bail!("--press {i},{j} is outside the {nx} × {ny} grid");
    }
    let topology = LemTopology::grid(nx, ny, h, args.length).context("grid")?;
    let centre = j * nx + i;
    let x0 = topology.positions_mm()[centre];
    let presses: Vec<Press> = match args.press_radius {
        None => vec![Press::depth(centre, args.depth)],
        Some(radius) => topology
            .positions_mm()
            .iter()
            .enumerate()
            .filter(|(_, p)| p.distance(x0) <= radius)
            .map(|(e, _)| Press::depth(e, args.depth))
            .collect(),
    };
    let mut solver = LemSolver::new(topology, material, &[])?;
    let solution = solver.solve(&presses, args.incompressible)?;
    if let Some(out) = &args.out {
        write_grid_csv(out, nx, h, &solution).with_context(|| format!("{}", out.display()))?;
    }
    if let Some(out) = &args.profile_out {
        let rows = solver
            .topology()
            .positions_mm()
            .iter()
            .zip(&solution.dl_mm)
            .map(|(p, &dl)| (p.distance(x0), dl));
        write_profile_csv(out, rows).with_context(|| format!("{}", out.display()))?;
    }
    report(args, &solver, &solution)
}

fn run_mesh(args: &LemArgs, mesh_path: &Path, material: LemMaterial) -> Result<()> {
    let Some(vertex) = args.press_vertex else {
        bail!("--mesh needs --press-vertex V");
    };
    let Some(out) = &args.out else {
        bail!("--mesh needs --out OUT for the deformed mesh");
    };
    let format = MeshFormat::from_path(out)?;
    let mesh = read_mesh(&crate::paths::input_file(
        mesh_path,
        "--mesh",
        "mesh file",
        None,
    )?)?;
    if vertex >= mesh.vertex_count() {
        bail!(
            "--press-vertex {vertex}: {} has only {} vertices",
            mesh_path.display(),
            mesh.vertex_count()
        );
    }
    let topology = LemTopology::from_mesh(&mesh, args.length)
        .with_context(|| format!("{}", mesh_path.display()))?;
    // Vertices on no triangle have no area and no neighbours: hold them in place.
    let isolated: Vec<usize> = topology
        .areas_mm2()
        .iter()
        .enumerate()
        .filter(|&(_, &a)| a == 0.0)
        .map(|(v, _)| v)
        .collect();
    if isolated.contains(&vertex) {
        bail!(
            "--press-vertex {vertex} of {} lies on no triangle",
            mesh_path.display()
        );
    }
    let mut solver = LemSolver::new(topology, material, &isolated)
        .with_context(|| format!("{}", mesh_path.display()))?;
    let solution = solver
        .solve(&[Press::depth(vertex, args.depth)], args.incompressible)
        .with_context(|| format!("{}", mesh_path.display()))?;
    let deformed = mesh.with_positions(solver.topology().displaced_positions(&solution.dl_mm))?;
    write_mesh(out, &deformed, format)?;
    report(args, &solver, &solution)
}

fn write_profile_csv(path: &Path, rows: impl Iterator<Item = (f64, f64)>) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "r_mm,displacement_mm")?;
    for (r, d) in rows {
        writeln!(w, "{r},{d}")?;
    }
    w.flush()
}

fn write_grid_csv(path: &Path, nx: usize, h: f64, s: &LemSolution) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "i,j,x_mm,y_mm,dl_mm")?;
    for (e, dl) in s.dl_mm.iter().enumerate() {
        let (i, j) = (e % nx, e / nx);
        writeln!(w, "{i},{j},{},{},{dl}", i as f64 * h, j as f64 * h)?;
    }
    w.flush()
}

fn report(args: &LemArgs, solver: &LemSolver, s: &LemSolution) -> Result<()> {
    // With a flat indenter every pressed element pushes back: the tool feels their sum.
    let force: f64 = s.forces_n.iter().sum();
    let volume = s.volume_change_mm3(solver.topology());
    let elements = solver.topology().len();
    if args.json {
        outln!(
            "{}",
            serde_json::json!({
                "force_n": force,
                "delta_p": s.delta_p,
                "volume_change_mm3": volume,
                "elements": elements,
                "incompressible": args.incompressible,
                "depth_mm": args.depth,
                "stiffness_n_per_mm": if args.depth != 0.0 { force / args.depth } else { f64::NAN },
            })
        )?;
    } else {
        outln!("elements:       {elements}")?;
        outln!("depth:          {} mm", args.depth)?;
        outln!("force:          {force:.6} N (positive pressing in)")?;
        outln!("ΔP:             {:.6e} N/mm²", s.delta_p)?;
        outln!("volume change:  {volume:.6e} mm³")?;
        if let Some(out) = &args.out {
            outln!("wrote           {}", out.display())?;
        }
    }
    Ok(())
}
