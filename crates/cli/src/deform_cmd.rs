//! `clem deform`: eq. 17 applied to a mesh file.

use crate::model_args::{ModelArgs, jump_note};
use crate::{parse, sanity};
use anyhow::Result;
use clap::{ArgGroup, Args};
use clem_geom::{DVec3, RayCaster};
use clem_io::{MeshFormat, read_mesh, write_mesh};
use clem_model::Deformer;
use std::path::PathBuf;

/// Arguments of `clem deform`.
#[derive(Debug, Args)]
#[command(group(ArgGroup::new("model_source").args(["model", "params"]).required(true)))]
pub struct DeformArgs {
    /// The rest mesh (OBJ, PLY, STL).
    #[arg(long)]
    mesh: PathBuf,
    /// x0: the touched point on the rest surface, X,Y,Z in mm.
    #[arg(long, value_parser = parse::vec3, allow_hyphen_values = true)]
    contact: DVec3,
    /// The tool tip, X,Y,Z in mm.
    #[arg(long, value_parser = parse::vec3, allow_hyphen_values = true)]
    tool: DVec3,
    #[command(flatten)]
    model: ModelArgs,
    /// The deformed mesh (format from the extension).
    #[arg(long)]
    out: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// Runs `clem deform`.
pub fn run(args: &DeformArgs) -> Result<()> {
    let profile = args.model.profile()?;
    crate::paths::output_file(&args.out, "--out", &crate::paths::MESH_EXTENSIONS)?;
    let format = MeshFormat::from_path(&args.out)?;
    let mesh = read_mesh(&crate::paths::input_file(
        &args.mesh,
        "--mesh",
        "mesh file",
        None,
    )?)?;
    let label = format!("--mesh {}", args.mesh.display());
    if let Some(warning) = sanity::mesh_units(&mesh, &label) {
        eprintln!("{warning}");
    }
    let c = args.contact;
    sanity::on_surface(
        &RayCaster::new(&mesh)?,
        c,
        &format!("--contact {},{},{}", c.x, c.y, c.z),
        &label,
    )?;
    let mut deformer = Deformer::new(mesh.positions(), profile)?;
    let moved = deformer.apply(args.contact, args.tool).len();
    let deformed = mesh.with_positions(deformer.positions().to_vec())?;
    write_mesh(&args.out, &deformed, format)?;
    if args.json {
        outln!(
            "{}",
            serde_json::json!({
                "vertices": mesh.vertex_count(),
                "moved": moved,
                "out": args.out.display().to_string(),
            })
        )?;
    } else {
        outln!(
            "moved {moved} of {} vertices; wrote {}",
            mesh.vertex_count(),
            args.out.display()
        )?;
        if let Some(note) = jump_note(&profile) {
            eprintln!("{note}");
        }
    }
    Ok(())
}
