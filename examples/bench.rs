//! The benchmark program (DESIGN.md's contract): one JSON object per line on stdout.
//!
//! `cargo run --release --example bench -- <scenario> [--key value ...]`
//!
//! Scenarios:
//! - `cantilever --res N --model linear|corotational --mass lumped|consistent --solver direct|cg`
//! - `step --shape box|torus|sphere --tets N --model … --solver … --steps K [--spin W]`
//! - `mesh --surface FILE.obj --tets N` (or `--shape torus|sphere` for a built-in surface)
//! - `notched_bar --res N --load F`, `wall --res N --load P`, `explode --shape S | --surface
//!   FILE --tets N --impulse J [--beta S]`: fracture (cracked elements, fragments, watertight
//!   fragments, time per step and where it went, mass and volume error)
//! - `render --scene shattered|balls --width W --height H --spp N --dt D --dmax M --ps P
//!   --gather θ --device cpu|gpu [--sweep]`: the ray tracer (frame time, rays per
//!   second, BVH build, RMSE against the all-branches, every-sample reference)
//! - `table`: the README's performance table (every variant above, in one run).

use std::collections::HashMap;
use std::time::Instant;

use bevy_fracture::sim::fem::FillOrdering;
use bevy_fracture::sim::mesh::{self, Resolution, TriSurface};
use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, ElementModel, LinearSolver, MassModel, TetMesh, Vec3};
use serde_json::{Value, json};

mod common;

type Args = HashMap<String, String>;

fn parse_args(rest: &[String]) -> Args {
    let mut a = Args::new();
    let mut it = rest.iter();
    while let Some(k) = it.next() {
        if let Some(k) = k.strip_prefix("--") {
            a.insert(k.to_string(), it.next().cloned().unwrap_or_default());
        }
    }
    a
}

fn get<'a>(a: &'a Args, k: &str, default: &'a str) -> &'a str {
    a.get(k).map(String::as_str).unwrap_or(default)
}

fn num<T: std::str::FromStr>(a: &Args, k: &str, default: T) -> T {
    a.get(k).and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn model(a: &Args) -> ElementModel {
    match get(a, "model", "linear") {
        "corotational" | "corot" => ElementModel::Corotational,
        _ => ElementModel::Linear,
    }
}

/// `--corotated exact|lagged` (`--drift` rad for lagged; default the library's).
fn corotated(a: &Args) -> bevy_fracture::sim::CorotatedSystem {
    use bevy_fracture::sim::CorotatedSystem;
    match a.get("corotated").map(String::as_str) {
        Some("exact") => CorotatedSystem::Exact,
        Some("lagged") => CorotatedSystem::Lagged {
            max_drift: num(a, "drift", CorotatedSystem::DEFAULT_DRIFT),
        },
        _ => BodySettings::default().corotated,
    }
}

fn mass(a: &Args) -> MassModel {
    match get(a, "mass", "lumped") {
        "consistent" => MassModel::Consistent,
        _ => MassModel::Lumped,
    }
}

fn solver(a: &Args) -> LinearSolver {
    match get(a, "solver", "direct") {
        "cg" => LinearSolver::ConjugateGradient {
            tolerance: num(a, "tol", 1e-8),
            max_iterations: num(a, "max-iter", 20000),
        },
        _ => LinearSolver::Direct,
    }
}

fn ordering(a: &Args) -> FillOrdering {
    match get(a, "ordering", "auto") {
        "amd" => FillOrdering::MinimumDegree,
        "nd" => FillOrdering::NestedDissection,
        _ => FillOrdering::Auto,
    }
}

fn name_of<T: std::fmt::Debug>(t: T) -> String {
    format!("{t:?}")
        .to_lowercase()
        .split(' ')
        .next()
        .unwrap_or("")
        .to_string()
}

/// Peak resident set size of this process, MB (Linux `VmHWM`).
fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmHWM:")).map(|l| l.to_string()))
        .and_then(|l| l.split_whitespace().nth(1).and_then(|kb| kb.parse::<f64>().ok()))
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

fn emit(v: Value) {
    println!("{v}");
}

/// A clamped cantilever (L = 1 m, h = 0.1 m, ν = 0) under a small tip load, settled to
/// static equilibrium by implicit Euler steps far longer than its first period.
fn cantilever(a: &Args) -> Value {
    let res: usize = num(a, "res", 4);
    let (l, h) = (1.0, 0.1);
    let material = ElasticMaterial::new(1e9, 0.0, 1000.0);
    let mesh = mesh::box_lattice(Vec3::zeros(), Vec3::new(l, h, h), [10 * res, res, res]).expect("box is valid");
    let tets = mesh.tet_count();
    let t0 = Instant::now();
    let settings = BodySettings {
        model: model(a),
        mass: mass(a),
        solver: solver(a),
        gravity: Vec3::zeros(),
        ordering: ordering(a),
        corotated: corotated(a),
        free_flight: num(a, "free_flight", 1usize) != 0,
    };
    let mut body = Body::new(mesh, material, settings).expect("valid body");
    body.pin_where(|p| p.x < 1e-9);
    let p = 1.0; // N, downwards: tip deflection 4 µm ≪ h, well inside the linear range.
    let tip_nodes = body.mesh().nodes_where(|x| (x.x - l).abs() < 1e-9);
    body.apply_surface_force(Vec3::new(0.0, -p, 0.0), |x| (x.x - l).abs() < 1e-9);
    let steps = body.settle(1.0, 1e-15, 200).expect("cantilever settles");
    let tip: Vec<f64> = tip_nodes
        .iter()
        .map(|&i| -(body.position(i as usize).y - body.mesh().nodes()[i as usize].y))
        .collect();
    let deflection = tip.iter().sum::<f64>() / tip.len() as f64;
    let inertia = h * h.powi(3) / 12.0;
    let analytic = p * l.powi(3) / (3.0 * material.youngs_modulus * inertia);
    let shear = p * l / ((5.0 / 6.0) * material.mu() * h * h);
    json!({
        "scenario": "cantilever", "res": res, "model": name_of(settings.model), "mass": name_of(settings.mass),
        "solver": name_of(settings.solver), "tets": tets, "dofs": body.dof_count(), "settle_steps": steps,
        "tip_deflection_m": deflection, "analytic_m": analytic, "timoshenko_m": analytic + shear,
        "rel_error": (deflection - analytic).abs() / analytic, "ms_total": t0.elapsed().as_secs_f64() * 1e3,
    })
}

fn shape_mesh(shape: &str, tets: usize) -> TetMesh {
    match shape {
        "torus" => mesh::torus(0.5, 0.2, Resolution::TargetTets(tets)).expect("torus"),
        "sphere" => mesh::sphere(0.5, Resolution::TargetTets(tets)).expect("sphere"),
        _ => {
            // A 2:1:1 box with about `tets` elements.
            let n = ((tets as f64 / 12.0).cbrt().round() as usize).max(1);
            mesh::box_lattice(Vec3::zeros(), Vec3::new(2.0, 1.0, 1.0), [2 * n, n, n]).expect("box")
        }
    }
}

/// A body pinned at its lowest tenth, sagging and swinging under gravity (or, with
/// `--spin W`, free and spinning at W rad/s about a tilted axis, falling): times the
/// factorisation and the median step.
fn step(a: &Args) -> Value {
    let shape = get(a, "shape", "torus").to_string();
    let tets: usize = num(a, "tets", 10_000);
    let steps: usize = num(a, "steps", 30);
    let dt: f64 = num(a, "dt", 1.0 / 60.0);
    let t_mesh = Instant::now();
    let mesh = shape_mesh(&shape, tets);
    let mesh_ms = t_mesh.elapsed().as_secs_f64() * 1e3;
    let settings = BodySettings {
        model: model(a),
        mass: mass(a),
        solver: solver(a),
        ordering: ordering(a),
        ..Default::default()
    };
    let mut body = Body::new(mesh, ElasticMaterial::new(1e7, 0.3, 1000.0), settings).expect("valid body");
    let spin: f64 = num(a, "spin", 0.0);
    if spin > 0.0 {
        let (c, omega) = (body.center_of_mass(), Vec3::new(0.3, 1.0, 0.2).normalize() * spin);
        let at = body.positions();
        body.set_velocities(|i, _| omega.cross(&(at[i] - c)));
    } else {
        let (lo, hi) = body.mesh().bounds();
        let cut = lo.y + 0.1 * (hi.y - lo.y);
        body.pin_where(|p| p.y <= cut);
    }
    let t = Instant::now();
    let first = body.step(dt).expect("first step");
    let first_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut times = Vec::with_capacity(steps);
    let mut iters = Vec::with_capacity(steps);
    let mut refactors = 0;
    for _ in 0..steps {
        let t = Instant::now();
        let s = body.step(dt).expect("step");
        times.push(t.elapsed().as_secs_f64() * 1e3);
        iters.push(s.iterations as f64);
        refactors += s.refactored as usize;
    }
    json!({
        "scenario": "step", "shape": shape, "tets": body.mesh().tet_count(), "dofs": body.dof_count(),
        "model": name_of(settings.model), "mass": name_of(settings.mass), "solver": name_of(settings.solver),
        "dt_s": dt, "steps": steps, "mesh_ms": mesh_ms, "factor_ms": first_ms, "first_refactored": first.refactored,
        "ordering": name_of(settings.ordering), "factor_nnz": body.factor_nnz(),
        "ms_per_step": median(times), "cg_iterations_median": median(iters), "refactors": refactors,
        "spin_rad_s": spin, "peak_rss_mb": peak_rss_mb(),
    })
}

fn mesh_scenario(a: &Args) -> Value {
    let tets: usize = num(a, "tets", 100_000);
    let (surface, name): (TriSurface, String) = match a.get("surface") {
        Some(path) => {
            let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("cannot read {path}: {e}"));
            (
                mesh::read_obj_surface(&bytes).unwrap_or_else(|e| panic!("{path}: {e}")),
                path.clone(),
            )
        }
        None => match get(a, "shape", "torus") {
            "sphere" => (mesh::sphere_surface(0.5, 6), "sphere".into()),
            _ => (mesh::torus_surface(0.5, 0.2, 256, 96), "torus".into()),
        },
    };
    let t = Instant::now();
    let m = mesh::tetrahedralize_surface(&surface, Resolution::TargetTets(tets)).expect("surface meshes");
    let ms = t.elapsed().as_secs_f64() * 1e3;
    json!({
        "scenario": "mesh", "surface": name, "target_tets": tets, "tets": m.tet_count(), "nodes": m.node_count(),
        "surface_triangles": surface.triangles.len(), "embedded_vertices": m.surface().vertex_count(), "ms": ms,
        "lattice_volume_m3": m.volume(), "material_volume_m3": m.material_volume(),
        "surface_volume_m3": surface.enclosed_volume(), "peak_rss_mb": peak_rss_mb(),
    })
}

/// What a run of breaking bodies measured, step by step.
#[derive(Default)]
struct BreakRun {
    /// Per step: step + fracture wall time, ms.
    total_ms: Vec<f64>,
    /// Per step: fracture time (topology update + rebuilding bodies), ms.
    fracture_ms: Vec<f64>,
    /// Per step: of fracture_ms, building the new bodies (assembly), ms.
    rebuild_ms: Vec<f64>,
    /// Per step: of fracture_ms, the crack criterion, ms.
    criterion_ms: Vec<f64>,
    /// Per step: of the topology update, drawing the splits' surfaces (thread time,
    /// overlapping rebuild_ms for large bodies), ms.
    surface_ms: Vec<f64>,
    /// Per step: of the step time, the steps that refactored, ms.
    refactor_ms: Vec<f64>,
    /// Root elements cut, in order.
    cracked: Vec<usize>,
    /// Steps at which a topology changed.
    changes: Vec<usize>,
    /// Worst relative mass and volume error over all bodies at any topology change.
    mass_err: f64,
    volume_err: f64,
}

/// Steps `set` for `steps` steps of `dt`, calling `load` before each, and measures;
/// with `trace`, each step's times, bodies and topology changes go to stderr.
fn run_breaking(
    set: &mut bevy_fracture::sim::fracture::FractureSet,
    steps: usize,
    dt: f64,
    trace: bool,
    mut load: impl FnMut(usize, &mut bevy_fracture::sim::fracture::FractureSet),
) -> BreakRun {
    let (mass, volume) = (set.total_mass(), set.material_volume());
    let mut run = BreakRun::default();
    for step in 0..steps {
        load(step, set);
        let t = Instant::now();
        let r = set.step(dt).expect("the bodies step");
        run.total_ms.push(t.elapsed().as_secs_f64() * 1e3);
        run.fracture_ms.push(r.fracture_seconds * 1e3);
        run.rebuild_ms.push(r.rebuild_seconds * 1e3);
        run.criterion_ms.push(r.criterion_seconds * 1e3);
        run.surface_ms.push(r.surface_seconds * 1e3);
        run.refactor_ms.push(r.refactor_seconds * 1e3);
        if trace {
            eprintln!(
                "step {step}: {:.2} ms, fracture {:.2} ms (summed over bodies), {} bodies, {} topology changes",
                t.elapsed().as_secs_f64() * 1e3,
                r.fracture_seconds * 1e3,
                set.bodies.len(),
                r.topology_changes
            );
            for c in &r.changes {
                eprintln!(
                    "  body {}: {} elements, {} newly cut, {} broken off, {:.2} ms",
                    c.body,
                    c.elements_before,
                    c.cracked,
                    c.broken_off,
                    c.seconds * 1e3
                );
            }
        }
        run.cracked.extend(r.cracked_elements);
        if r.topology_changes > 0 {
            run.changes.push(step);
            run.mass_err = run.mass_err.max((set.total_mass() - mass).abs() / mass);
            run.volume_err = run.volume_err.max((set.material_volume() - volume).abs() / volume);
        }
    }
    run
}

/// The figures every fracture scenario prints (the contract): cracked
/// elements, fragments and how many of them have a closed, outward surface, time per
/// step and where it went, mass and volume conservation.
fn break_figures(set: &bevy_fracture::sim::fracture::FractureSet, run: &BreakRun, tets: usize) -> Value {
    let steps = run.total_ms.len().max(1) as f64;
    // Bodies with nothing to draw ("void"; fracture glues pieces of the mesher's
    // scaffolding alone back to their material, so this should read 0), counted apart.
    let surfaced: Vec<&Body> = set.drawn_bodies().collect();
    let volumes: Vec<_> = surfaced.iter().map(|b| b.enclosed_volume()).collect();
    let watertight = volumes.iter().filter(|v| v.as_ref().is_ok_and(|&v| v > 0.0)).count();
    // Of the others, those with an open edge, and those closed but turned inside out
    // (enclosing no positive volume: elements inverted, as a blast far past what one
    // step resolves leaves linear ones).
    let open = volumes.iter().filter(|v| v.is_err()).count();
    // Once the fragments exist: the steps after the last topology change.
    let settled: Vec<f64> = match run.changes.last() {
        Some(&last) if last + 1 < run.total_ms.len() => run.total_ms[last + 1..].to_vec(),
        _ => run.total_ms.clone(),
    };
    let per_cut = |ms: &[f64]| {
        if run.cracked.is_empty() {
            0.0
        } else {
            ms.iter().sum::<f64>() * 1e3 / run.cracked.len() as f64
        }
    };
    // The topology update: fracture less assembly and the criterion (which runs every
    // step, cracking or not).
    let topology: Vec<f64> = run
        .fracture_ms
        .iter()
        .zip(&run.rebuild_ms)
        .zip(&run.criterion_ms)
        .map(|((f, r), c)| f - r - c)
        .collect();
    json!({
        "tets": tets, "tets_after": set.bodies.iter().map(|(b, _)| b.mesh().tet_count()).sum::<usize>(),
        "cracked_elements": run.cracked.len(), "topology_changes": run.changes.len(),
        "fragments": surfaced.len(), "fragments_total": set.bodies.len(), "watertight_fragments": watertight,
        "void_fragments": set.bodies.len() - surfaced.len(),
        "open_fragments": open, "inside_out_fragments": surfaced.len() - watertight - open,
        "largest_fragment_tets": set.bodies.iter().map(|(b, _)| b.mesh().tet_count()).max().unwrap_or(0),
        "ms_per_step": median(settled), "ms_per_step_all": median(run.total_ms.clone()),
        // The mean of all steps (the run's time over its steps): steadier than the
        // medians where steps fall into two groups (re-splitting or not), whose
        // median can jump between them from run to run.
        "ms_per_step_mean": run.total_ms.iter().sum::<f64>() / steps,
        "fracture_ms": run.fracture_ms.iter().sum::<f64>() / steps,
        "topology_ms": topology.iter().sum::<f64>() / steps,
        "rebuild_ms": run.rebuild_ms.iter().sum::<f64>() / steps,
        "criterion_ms": run.criterion_ms.iter().sum::<f64>() / steps,
        "surface_ms": run.surface_ms.iter().sum::<f64>() / steps,
        "refactor_ms": run.refactor_ms.iter().sum::<f64>() / steps,
        "topology_us_per_cut_element": per_cut(&topology),
        "mass_rel_error": run.mass_err, "volume_rel_error": run.volume_err,
        "factor_nnz": set.bodies.iter().map(|(b, _)| b.factor_nnz()).sum::<usize>(),
    })
}

fn merge_into(a: &mut Value, b: Value) {
    if let (Some(a), Value::Object(b)) = (a.as_object_mut(), b) {
        a.extend(b);
    }
}

fn merge(mut a: Value, b: Value) -> Value {
    if let (Some(a), Value::Object(b)) = (a.as_object_mut(), b) {
        a.extend(b);
    }
    a
}

fn criterion_of(a: &Args, default_weibull: Option<f64>) -> bevy_fracture::sim::fracture::CrackCriterion {
    use bevy_fracture::sim::fracture::{CrackCriterion, StrengthSpread};
    let weibull = a.get("weibull").and_then(|m| m.parse::<f64>().ok()).or(default_weibull);
    CrackCriterion {
        spatial_smoothing: num(a, "smoothing", 0.5),
        stress_time_constant: num(a, "temporal", 0.0),
        spread: match weibull {
            Some(modulus) if modulus > 0.0 => StrengthSpread::Weibull {
                modulus,
                seed: num(a, "seed", 1u64),
            },
            _ => StrengthSpread::None,
        },
        max_cracks_per_step: num(a, "max-cracks", 64),
    }
}

/// A notched bar (1 m × 0.1 m × 0.1 m, notch a quarter deep at mid-length) clamped at
/// one end and pulled at the other by a load ramped over 30 steps, cracking until it
/// comes apart.
fn notched_bar(a: &Args) -> Value {
    use bevy_fracture::sim::fracture::FractureSet;
    let res: usize = num(a, "res", 4);
    let load: f64 = num(a, "load", 1e4);
    let steps: usize = num(a, "steps", 120);
    let d_max: f64 = num(a, "dmax", 1.5e6);
    let notch = |i: usize, j: usize| (i == 5 * res - 1 || i == 5 * res) && j + 1 == res;
    let mesh = mesh::box_lattice_where(
        Vec3::zeros(),
        Vec3::new(1.0, 0.1, 0.1),
        [10 * res, res, res],
        |i, j, _| !notch(i, j),
    )
    .expect("valid notched bar");
    let original = mesh.clone();
    let tets = mesh.tet_count();
    let material = ElasticMaterial::new(1e8, 0.0, 1000.0).with_fracture_stress(d_max);
    let settings = BodySettings {
        gravity: Vec3::zeros(),
        model: model(a),
        ..Default::default()
    };
    let mut body = Body::new(mesh, material, settings).expect("valid body");
    body.pin_where(|p| p.x < 1e-9);
    let criterion = criterion_of(a, None);
    let mut set = FractureSet::new(body, criterion);
    let run = run_breaking(&mut set, steps, 1e-3, num(a, "trace", 0usize) != 0, |step, set| {
        let ramp = (step as f64 / 30.0).min(1.0);
        for (body, _) in &mut set.bodies {
            body.apply_surface_force(Vec3::new(load * ramp, 0.0, 0.0), |p| (p.x - 1.0).abs() < 1e-9);
        }
    });
    // Where the crack went: the x of every cut element's centroid.
    let xs: Vec<f64> = run
        .cracked
        .iter()
        .map(|&e| {
            original.tets()[e]
                .iter()
                .map(|&n| original.nodes()[n as usize].x)
                .sum::<f64>()
                / 4.0
        })
        .collect();
    let mean_x = xs.iter().sum::<f64>() / xs.len().max(1) as f64;
    let spread_x = (xs.iter().map(|x| (x - mean_x).powi(2)).sum::<f64>() / xs.len().max(1) as f64).sqrt();
    merge(
        json!({
            "scenario": "notched_bar", "res": res, "load_n": load, "dmax_pa": d_max, "steps": steps,
            "model": name_of(settings.model),
            "spatial_smoothing": criterion.spatial_smoothing, "stress_time_constant_s": criterion.stress_time_constant,
            "weibull_modulus": a.get("weibull").and_then(|m| m.parse::<f64>().ok()),
            "crack_mean_x_m": mean_x, "crack_spread_x_m": spread_x,
        }),
        break_figures(&set, &run, tets),
    )
}

/// The paper's Fig. 2: a 2 m × 1 m × 0.1 m wall clamped along its base, pushed over
/// by a pressure on its face ramped over 0.1 s, fails at its base. `--res N`: N cells
/// through the thickness (10N × 5N × N cells); `--load`: pressure, Pa.
fn wall(a: &Args) -> Value {
    use bevy_fracture::sim::fracture::FractureSet;
    let res: usize = num(a, "res", 2);
    let pressure: f64 = num(a, "load", 6e3);
    let steps: usize = num(a, "steps", 300);
    let d_max: f64 = num(a, "dmax", 2e5);
    let (w, h, t) = (2.0, 1.0, 0.1);
    let mesh = mesh::box_lattice(Vec3::zeros(), Vec3::new(w, h, t), [10 * res, 5 * res, res]).expect("wall");
    let original = mesh.clone();
    let tets = mesh.tet_count();
    let material = ElasticMaterial::new(1e8, 0.2, 2400.0).with_fracture_stress(d_max);
    let settings = BodySettings {
        model: model(a),
        ..Default::default()
    };
    let mut body = Body::new(mesh, material, settings).expect("valid body");
    body.pin_where(|p| p.y < 1e-9);
    let mut set = FractureSet::new(body, criterion_of(a, None));
    let run = run_breaking(&mut set, steps, 1e-3, num(a, "trace", 0usize) != 0, |step, set| {
        let p = pressure * (step as f64 / 100.0).min(1.0);
        for (body, _) in &mut set.bodies {
            body.apply_surface_force(Vec3::new(0.0, 0.0, -p * w * h), |x| (x.z - t).abs() < 1e-9);
        }
    });
    // The first elements to crack, and the analytic bending stress at the base of a
    // cantilever plate under a uniform pressure: σ = 6 M / t², M = p H² / 2.
    let first: Vec<f64> = run
        .cracked
        .iter()
        .take(16)
        .map(|&e| {
            original.tets()[e]
                .iter()
                .map(|&n| original.nodes()[n as usize].y)
                .sum::<f64>()
                / 4.0
        })
        .collect();
    merge(
        json!({
            "scenario": "wall", "res": res, "load_pa": pressure, "dmax_pa": d_max, "steps": steps,
            "model": name_of(settings.model), "base_stress_analytic_pa": 3.0 * pressure * h * h / (t * t),
            "first_cracks_max_y_m": first.iter().cloned().fold(f64::NAN, f64::max),
        }),
        break_figures(&set, &run, tets),
    )
}

/// A body blown apart from its centre (the paper's Figs. 4–7): `--shape
/// sphere|torus|box` or `--surface FILE.obj`, `--tets N`, `--impulse` (N·s, total, over
/// a blast radius of 1.5 × the body's half-size), a Weibull strength spread
/// (`--weibull`, default 6), stiffness-proportional damping `--beta` (s, default 0),
/// free fall without ground.
fn explode(a: &Args) -> Value {
    use bevy_fracture::sim::fracture::FractureSet;
    let tets: usize = num(a, "tets", 10_000);
    let steps: usize = num(a, "steps", 60);
    let d_max: f64 = num(a, "dmax", 1e5);
    let young: f64 = num(a, "young", 1e8);
    let dt: f64 = num(a, "dt", 1e-3);
    let (mesh, name) = match a.get("surface") {
        Some(path) => {
            let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("cannot read {path}: {e}"));
            let surface = mesh::read_obj_surface(&bytes).unwrap_or_else(|e| panic!("{path}: {e}"));
            let m = mesh::tetrahedralize_surface(&surface, Resolution::TargetTets(tets)).expect("surface meshes");
            (m, path.clone())
        }
        None => {
            let shape = get(a, "shape", "sphere").to_string();
            (shape_mesh(&shape, tets), shape)
        }
    };
    let n = mesh.tet_count();
    let (lo, hi) = mesh.bounds();
    let center = (lo + hi) / 2.0;
    let half = (hi - lo).max() / 2.0;
    let beta: f64 = num(a, "beta", 0.0);
    let material = ElasticMaterial::new(young, 0.25, 2000.0)
        .with_fracture_stress(d_max)
        .with_damping(bevy_fracture::sim::Damping::Rayleigh { alpha: 0.0, beta });
    let settings = BodySettings {
        model: model(a),
        ..Default::default()
    };
    let mut body = Body::new(mesh, material, settings).expect("valid body");
    let impulse: f64 = num(a, "impulse", 20.0 * body.total_mass());
    let energy = body.apply_explosion(center, impulse, 1.5 * half);
    let mut set = FractureSet::new(body, criterion_of(a, Some(6.0)));
    let run = run_breaking(&mut set, steps, dt, num(a, "trace", 0usize) != 0, |_, _| {});
    merge(
        json!({
            "scenario": "explode", "shape": name, "impulse_ns": impulse, "blast_energy_j": energy,
            "young_pa": young, "dmax_pa": d_max, "dt_s": dt, "steps": steps, "model": name_of(settings.model), "beta_s": beta,
            "peak_rss_mb": peak_rss_mb(),
        }),
        break_figures(&set, &run, n),
    )
}

/// The ray tracer (paper §2) on the bursting marble and glass balls of
/// `shatter_render` (`--scene shattered`, 8 ms after the blasts; `--scene balls`,
/// before): per setting, the frame time, rays per second, BVH build time, triangles
/// and the RMSE against an all-branches reference (d_t = the depth limit, no roulette;
/// same pixels, jitter and depth limit, so the RMSE is the estimator's noise).
/// `--device gpu` renders with the WGSL tracer on the render device and reports its
/// time (dispatch to readback) and its RMSE against the CPU on the same setting; the
/// rays are the CPU's count for that setting (the GPU samples identically). `--sweep`
/// runs d_t ∈ {0…4} × P_s ∈ {0.3, 0.5, 0.7} (d_max = d_t + 2), then the subsurface
/// gather's θ ∈ {0, 0.1, 0.3, 0.6, 1} with every branch traced, in one run.
fn render(a: &Args) -> Vec<Value> {
    use bevy_fracture::render::specular::SpecularSettings;
    use bevy_fracture::render::{TraceSettings, render_cpu_with_stats};
    let (w, h): (u32, u32) = (num(a, "width", 160), num(a, "height", 100));
    let spp: u32 = num(a, "spp", 4);
    let max_depth: u32 = num(a, "max-depth", 12);
    let scene_name = get(a, "scene", "shattered").to_string();
    let device = get(a, "device", "cpu").to_string();
    let mut sets = common::bursting::bursting_balls(num(a, "tets", 3000));
    if scene_name == "shattered" {
        for _ in 0..8 {
            for set in &mut sets {
                set.step(1e-3).expect("the bodies step");
            }
        }
    }
    let (scene, pieces) = common::bursting::scene_of(&sets);
    let camera = common::bursting::camera(w, h);
    // BVHs built from nothing, and refitted the next frame (the same triangles, keyed).
    let keyed = common::bursting::keyed_scene_of(&sets);
    let mut cache = bevy_fracture::render::BvhCache::default();
    let built = keyed.packed_with(&mut cache).bvh_seconds;
    let refit = keyed.packed_with(&mut cache).bvh_seconds;
    let at = |dt: u32, dmax: u32, ps: f64, theta: f64| TraceSettings {
        samples_per_pixel: spp,
        seed: 1,
        gather_accuracy: theta,
        specular: SpecularSettings {
            split_depth: dt,
            roulette_depth: dmax,
            termination: ps,
            max_depth,
        },
    };
    // The reference traces every branch and sums every irradiance sample.
    let (reference, _) = render_cpu_with_stats(&scene, &camera, &at(max_depth, max_depth, 0.0, 0.0));
    let theta: f64 = num(a, "gather", 0.3);
    let configs: Vec<(u32, u32, f64, f64)> = if a.contains_key("sweep") {
        let branches = (0..=4).flat_map(|dt| [0.3, 0.5, 0.7].map(|ps| (dt, dt + 2, ps, theta)));
        let gathers = [0.0, 0.1, 0.3, 0.6, 1.0].map(|t| (max_depth, max_depth, 0.0, t));
        branches.chain(gathers).collect()
    } else {
        vec![(num(a, "dt", 2), num(a, "dmax", 8), num(a, "ps", 0.5), theta)]
    };
    configs
        .into_iter()
        .map(|(dt, dmax, ps, theta)| {
            let settings = at(dt, dmax, ps, theta);
            let t = Instant::now();
            let (cpu, stats) = render_cpu_with_stats(&scene, &camera, &settings);
            let cpu_secs = t.elapsed().as_secs_f64();
            let mut row = json!({
                "scenario": "render", "scene": scene_name, "device": device, "width": w, "height": h, "spp": spp,
                "dt": dt, "dmax": dmax, "ps": ps, "gather": theta, "max_depth": max_depth, "fragments": pieces,
                "triangles": scene.triangle_count(), "bvh_build_ms": built * 1e3, "bvh_refit_ms": refit * 1e3,
                "rays": stats.rays, "mean_radiance": cpu.mean(),
            });
            if device == "gpu" {
                #[cfg(feature = "render")]
                match bevy_fracture::render::gpu::render_on_device(&scene, &camera, &settings) {
                    Ok((gpu, secs)) => merge_into(
                        &mut row,
                        json!({
                            "ms_per_frame": secs * 1e3, "rays_per_s": stats.rays as f64 / secs,
                            "rmse_vs_reference": gpu.rmse(&reference), "rmse_vs_cpu": gpu.rmse(&cpu),
                            "cpu_ms_per_frame": cpu_secs * 1e3,
                        }),
                    ),
                    Err(e) => merge_into(&mut row, json!({ "error": e.to_string() })),
                }
                #[cfg(not(feature = "render"))]
                merge_into(&mut row, json!({ "error": "built without the render feature" }));
            } else {
                merge_into(
                    &mut row,
                    json!({
                        "ms_per_frame": cpu_secs * 1e3, "rays_per_s": stats.rays as f64 / cpu_secs,
                        "rmse_vs_reference": cpu.rmse(&reference),
                    }),
                );
            }
            row
        })
        .collect()
}

/// The scene's bodies at the end of a rapier run.
#[cfg(feature = "rapier")]
struct Census {
    /// Bodies simulated by FEM plus those handed to rapier.
    fragments: usize,
    rigid: usize,
    asleep: usize,
}

#[cfg(feature = "rapier")]
fn census(world: &mut bevy::prelude::World) -> Census {
    use bevy::prelude::With;
    use bevy_fracture::prelude::{RigidFragment, SimBody, Sleeping};
    let fem = world.query::<&SimBody>().iter(world).count();
    let rigid = world.query::<&RigidFragment>().iter(world).count();
    let asleep = world.query_filtered::<(), With<Sleeping>>().iter(world).count();
    Census {
        fragments: fem + rigid,
        rigid,
        asleep,
    }
}

/// After a step of a scene on the ground (top at y = 0) ending at time `t`, s: the
/// deepest any FEM body's surface went below it, m, and when the scene came to rest
/// (kinetic energy below 1e-4 J/kg, and staying there), s.
#[cfg(feature = "rapier")]
fn watch_scene(world: &mut bevy::prelude::World, t: f64, deepest: &mut f64, rest_time: &mut Option<f64>) {
    use bevy_fracture::prelude::SimBody;
    let low = common::torus_drop::lowest_fem_point(world);
    if low.is_finite() {
        *deepest = deepest.max(-low);
    }
    let (mut ke, mut mass) = (0.0, 0.0);
    for b in world.query::<&SimBody>().iter(world) {
        ke += b.0.kinetic_energy();
        mass += b.0.total_mass();
    }
    match (ke < 1e-4 * mass.max(1e-300), *rest_time) {
        (true, None) => *rest_time = Some(t),
        (false, Some(_)) => *rest_time = None,
        _ => {}
    }
}

/// A torus dropped on rapier ground (Fig. 1) in the real Bevy + rapier app: per step
/// wall time split into contact / solve / fracture, fragments, deepest penetration,
/// when everything came to rest (`--corotated exact|lagged`, `--drift` rad: the
/// corotated system; `--trace 1`: every step's times).
#[cfg(feature = "rapier")]
fn torus_drop(a: &Args) -> Value {
    use bevy::prelude::*;
    use bevy_fracture::prelude::FractureTimings;
    let tets = num(a, "tets", 10_000usize);
    let height = num(a, "height", 1.0f64);
    let name = get(a, "material", "glass").to_string();
    let steps = num(a, "steps", 240usize);
    let hz = num(a, "hz", 60.0f64);
    let rigidify = num(a, "rigidify", 1usize) != 0;
    // `--trace 1`: each step's times on stderr.
    let trace = num(a, "trace", 0usize) != 0;
    let mut app = common::torus_drop::rapier_app(hz);
    let mut settings = app
        .world_mut()
        .resource_mut::<bevy_fracture::prelude::FractureSettings>();
    settings.rigidify.enabled = rigidify;
    settings.contact.warm_start = num(a, "warm", 0usize) != 0;
    // Before the torus is spawned: a body takes the settings it is made with.
    settings.corotated = corotated(a);
    settings.free_flight = num(a, "free_flight", 1usize) != 0;
    app.world_mut().spawn(common::torus_drop::body(
        tets,
        height,
        common::torus_drop::material(&name),
    ));
    let (mut total, mut contact, mut solve, mut fracture) = (vec![], vec![], vec![], vec![]);
    let (mut deepest, mut rest_time) = (0.0f64, None);
    let size = 2.0 * (common::torus_drop::MAJOR + common::torus_drop::MINOR);
    for step in 0..steps {
        *app.world_mut().resource_mut::<FractureTimings>() = FractureTimings::default();
        let t = Instant::now();
        app.update();
        total.push(t.elapsed().as_secs_f64() * 1e3);
        let world = app.world_mut();
        let tm = world.resource::<FractureTimings>().clone();
        contact.push(tm.contact_s * 1e3);
        solve.push(tm.solve_s * 1e3);
        fracture.push(tm.fracture_s * 1e3);
        if trace {
            eprintln!(
                "step {step} total {:.2} contact {:.2} solve {:.2} fracture {:.2} ms",
                total[step], contact[step], solve[step], fracture[step]
            );
        }
        watch_scene(world, (step + 1) as f64 / hz, &mut deepest, &mut rest_time);
    }
    let end = census(app.world_mut());
    // The settled scene: the last second's steps.
    let settled = total[total.len().saturating_sub(hz as usize)..].to_vec();
    json!({
        "scenario": "torus_drop", "tets": tets, "height_m": height, "material": name, "steps": steps,
        "dt_s": 1.0 / hz,
        "rigidify": rigidify, "corotated": format!("{:?}", corotated(a)), "free_flight": num(a, "free_flight", 1usize) != 0, "warm_start": num(a, "warm", 0usize) != 0,
        "fragments": end.fragments,
        "rigid_fragments": end.rigid,
        "settled_ms_per_step": median(settled),
        "max_penetration_m": deepest,
        "max_penetration_rel": deepest / size,
        "rest_time_s": rest_time,
        "ms_per_step": median(total.clone()),
        "contact_ms": median(contact),
        "solve_ms": median(solve),
        "fracture_ms": median(fracture),
        "max_ms_per_step": total.iter().cloned().fold(0.0, f64::max),
        "mean_ms_per_step": total.iter().sum::<f64>() / total.len().max(1) as f64,
        "peak_rss_mb": peak_rss_mb(),
    })
}

/// Many bodies dropped into a box: `pile --bodies N --cells C --size M --material name
/// --steps K` (`--whole 1`: intact bodies at rest handed to rapier; `--rigidify 0`:
/// nothing handed over). Depths and rest are the FEM bodies'.
#[cfg(feature = "rapier")]
fn pile(a: &Args) -> Value {
    use bevy_fracture::prelude::{FractureTimings, SimBody};
    let count = num(a, "bodies", 16usize);
    let cells = num(a, "cells", 3usize);
    let size = num(a, "size", 0.2f64);
    let name = get(a, "material", "tough").to_string();
    let steps = num(a, "steps", 240usize);
    let hz = num(a, "hz", 60.0f64);
    let edges = num(a, "edges", 1usize) != 0;
    let warm = num(a, "warm", 0usize) != 0;
    let mut app = common::torus_drop::pile(count, size, cells, common::torus_drop::material(&name), hz);
    {
        let mut settings = app
            .world_mut()
            .resource_mut::<bevy_fracture::prelude::FractureSettings>();
        if let Some(v) = a.get("sleep_speed").and_then(|v| v.parse::<f32>().ok()) {
            settings.sleep_speed = v;
        }
        settings.contact.edge_points = edges;
        settings.contact.warm_start = warm;
        settings.contact.max_iterations = num(a, "sweeps", settings.contact.max_iterations);
        settings.free_flight = num(a, "free_flight", 1usize) != 0;
        // `--whole 1`: intact cubes at rest are handed to rapier too.
        settings.rigidify.whole_bodies = num(a, "whole", 0usize) != 0;
        settings.rigidify.enabled = num(a, "rigidify", 1usize) != 0;
    }
    let world = app.world_mut();
    let tets: usize = world
        .query::<&SimBody>()
        .iter(world)
        .map(|b| b.0.mesh().tet_count())
        .sum();
    let (mut total, mut contact, mut overlap) = (vec![], vec![], vec![]);
    let (mut deepest, mut rest_time) = (0.0f64, None);
    for step in 0..steps {
        *app.world_mut().resource_mut::<FractureTimings>() = FractureTimings::default();
        let t = Instant::now();
        app.update();
        total.push(t.elapsed().as_secs_f64() * 1e3);
        let world = app.world_mut();
        let timings = world.resource::<FractureTimings>();
        contact.push(timings.contact_s * 1e3);
        overlap.push(timings.max_penetration_m);
        watch_scene(world, (step + 1) as f64 / hz, &mut deepest, &mut rest_time);
    }
    let end = census(app.world_mut());
    let last = total.len().saturating_sub(hz as usize);
    let settled = total[last..].to_vec();
    json!({
        "scenario": "pile", "bodies": count, "tets": tets, "material": name, "edge_points": edges,
        "warm_start": warm, "sweeps": app.world().resource::<bevy_fracture::prelude::FractureSettings>().contact.max_iterations,
        "steps": steps, "dt_s": 1.0 / hz,
        "fragments": end.fragments,
        "rigid_fragments": end.rigid,
        "asleep": end.asleep,
        "max_penetration_m": deepest,
        "max_contact_depth_m": overlap.iter().copied().fold(0.0, f64::max),
        "settled_contact_depth_m": overlap[last..].iter().copied().fold(0.0, f64::max),
        "rest_time_s": rest_time,
        "ms_per_step": median(total),
        "settled_ms_per_step": median(settled),
        "contact_ms": median(contact),
        "peak_rss_mb": peak_rss_mb(),
    })
}

/// A body blown apart on rapier ground (`--shape`, `--tets`, `--impulse` in units of
/// its mass × m/s, `--young`, `--dmax`, `--max-cracks`, `--weibull`, `--sleep_speed`,
/// `--overlap`, `--max_strain` (the hand-over's strain energy, J/kg), `--free_flight`) at the game's
/// step, or its first `--blast_steps` steps at `--blast_hz`: how many pieces, how many
/// handed to rapier, and the cost of the settled scene (`--rigidify 1|0`).
#[cfg(feature = "rapier")]
fn scatter(a: &Args) -> Value {
    use bevy::prelude::*;
    use bevy::time::TimeUpdateStrategy;
    use bevy_fracture::prelude::{FracturableBody, FractureSettings, FractureTimings, SimBody};
    let tets = num(a, "tets", 10_000usize);
    let steps = num(a, "steps", 300usize);
    let hz = num(a, "hz", 60.0f64);
    // The blast phase: its first `blast_steps` steps at `blast_hz` (the explosion's
    // own time scale, so the cracks run), then the game's `hz`.
    let blast_hz = num(a, "blast_hz", hz);
    let blast_steps = num(a, "blast_steps", 0usize);
    let young = num(a, "young", 1e8f64);
    let d_max = num(a, "dmax", 1e5f64);
    let kick = num(a, "impulse", 10.0f64);
    let rigidify = num(a, "rigidify", 1usize) != 0;
    let warm = num(a, "warm", 0usize) != 0;
    let trace = num(a, "trace", 0usize) != 0;
    let shape = get(a, "shape", "sphere").to_string();
    let mesh = shape_mesh(&shape, tets);
    let (lo, hi) = mesh.bounds();
    let (center, half) = ((lo + hi) / 2.0, (hi - lo).max() / 2.0);
    let mut app = common::torus_drop::rapier_app(if blast_steps > 0 { blast_hz } else { hz });
    {
        let mut settings = app.world_mut().resource_mut::<FractureSettings>();
        settings.rigidify.enabled = rigidify;
        settings.contact.warm_start = warm;
        if let Some(v) = a.get("sleep_speed").and_then(|v| v.parse::<f32>().ok()) {
            settings.sleep_speed = v;
        }
        settings.contact.max_iterations = num(a, "sweeps", settings.contact.max_iterations);
        settings.free_flight = num(a, "free_flight", 1usize) != 0;
        settings.rigidify.overlap_allowance = num(a, "overlap", settings.rigidify.overlap_allowance);
        settings.rigidify.max_strain_energy = num(a, "max_strain", settings.rigidify.max_strain_energy);
        if a.contains_key("max-cracks") || a.contains_key("weibull") {
            settings.crack = criterion_of(a, None);
        }
    }
    let material = ElasticMaterial::new(young, 0.25, 2000.0).with_fracture_stress(d_max);
    let e = app
        .world_mut()
        .spawn((
            FracturableBody::new(mesh, material),
            Transform::from_xyz(-center.x as f32, (half - center.y + 0.05) as f32, -center.z as f32),
        ))
        .id();
    app.update();
    {
        let mut body = app.world_mut().get_mut::<SimBody>(e).expect("the body is simulated");
        let c = body.0.center_of_mass();
        let impulse = kick * body.0.total_mass();
        body.0.apply_explosion(c, impulse, 1.5 * half);
    }
    let mut total = vec![];
    // Per step: the tetrahedra of the bodies stepped in FEM (awake) and the contacts
    // found. They are what the step's cost follows, and unlike its time they do not
    // move with the machine's load: a run is deterministic.
    let mut work: Vec<(usize, usize)> = vec![];
    for step in 0..steps {
        if blast_steps > 0 && step == blast_steps {
            app.insert_resource(Time::<Fixed>::from_hz(hz))
                .insert_resource(TimeUpdateStrategy::ManualDuration(std::time::Duration::from_secs_f64(
                    1.0 / hz,
                )));
        }
        *app.world_mut().resource_mut::<FractureTimings>() = FractureTimings::default();
        let t = Instant::now();
        app.update();
        total.push(t.elapsed().as_secs_f64() * 1e3);
        {
            use bevy_fracture::prelude::{SimBody, Sleeping};
            let world = app.world_mut();
            let awake: usize = world
                .query_filtered::<&SimBody, bevy::prelude::Without<Sleeping>>()
                .iter(world)
                .map(|b| b.0.mesh().tet_count())
                .sum();
            work.push((awake, world.resource::<FractureTimings>().contacts));
        }
        if trace {
            let c = census(app.world_mut());
            let world = app.world_mut();
            let meshes = world
                .query_filtered::<&bevy_rapier3d::prelude::Collider, bevy::prelude::With<bevy_fracture::prelude::RigidFragment>>()
                .iter(world)
                .filter(|c| c.raw.as_trimesh().is_some())
                .count();
            let t = world.resource::<FractureTimings>();
            eprintln!(
                "step {step}: {:.2} ms (contact {:.2}, solve {:.2}, fracture {:.2}; {} contacts, deepest {:.1} mm), {} pieces, {} rigid ({meshes} with a mesh collider), {} asleep",
                total[step],
                t.contact_s * 1e3,
                t.solve_s * 1e3,
                t.fracture_s * 1e3,
                t.contacts,
                t.max_penetration_m * 1e3,
                c.fragments,
                c.rigid,
                c.asleep
            );
        }
    }
    let end = census(app.world_mut());
    if trace {
        // What keeps the pieces left in FEM there: their strain and kinetic energy per
        // mass against the hand-over's threshold, and whether they sleep.
        use bevy_fracture::plugin::{RelaxedTime, Sleeping};
        let world = app.world_mut();
        let mut q = world.query::<(&SimBody, &RelaxedTime, Option<&Sleeping>)>();
        for (b, relaxed, asleep) in q.iter(world) {
            let m = b.0.total_mass();
            eprintln!(
                "fem piece: {} tets, {:.3} kg, strain {:.2e} J/kg, kinetic {:.2e} J/kg, relaxed {:.2} s{}",
                b.0.mesh().tet_count(),
                m,
                b.0.elastic_energy() / m,
                b.0.kinetic_energy() / m,
                relaxed.0,
                if asleep.is_some() { ", asleep" } else { "" }
            );
        }
    }
    let settled = total[total.len().saturating_sub(hz as usize)..].to_vec();
    let last = &work[work.len().saturating_sub(hz as usize)..];
    let mean = |f: fn(&(usize, usize)) -> usize| last.iter().map(f).sum::<usize>() as f64 / last.len().max(1) as f64;
    json!({
        "scenario": "scatter", "shape": shape, "tets": tets, "young_pa": young, "dmax_pa": d_max,
        "impulse_per_kg": kick, "steps": steps, "dt_s": 1.0 / hz, "blast_steps": blast_steps,
        "blast_dt_s": 1.0 / blast_hz, "rigidify": rigidify, "warm_start": warm,
        "sleep_speed_m_s": app.world().resource::<FractureSettings>().sleep_speed,
        "sweeps": app.world().resource::<FractureSettings>().contact.max_iterations,
        "overlap_allowance_m": app.world().resource::<FractureSettings>().rigidify.overlap_allowance,
        "fragments": end.fragments, "rigid_fragments": end.rigid, "asleep": end.asleep,
        "ms_per_step": median(total), "settled_ms_per_step": median(settled),
        "settled_awake_fem_tets": mean(|w| w.0), "settled_contacts": mean(|w| w.1),
        "peak_rss_mb": peak_rss_mb(),
    })
}

fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let Some(scenario) = argv.first() else {
        eprintln!("usage: bench <cantilever|step|mesh|table> [--key value ...]");
        std::process::exit(2);
    };
    let a = parse_args(&argv[1..]);
    match scenario.as_str() {
        "cantilever" => emit(cantilever(&a)),
        "step" => emit(step(&a)),
        "mesh" => emit(mesh_scenario(&a)),
        "notched_bar" => emit(notched_bar(&a)),
        "wall" => emit(wall(&a)),
        "explode" => emit(explode(&a)),
        "render" => render(&a).into_iter().for_each(emit),
        #[cfg(feature = "rapier")]
        "torus_drop" => emit(torus_drop(&a)),
        #[cfg(feature = "rapier")]
        "pile" => emit(pile(&a)),
        #[cfg(feature = "rapier")]
        "scatter" => emit(scatter(&a)),
        "table" => {
            // Each row in its own process, so `peak_rss_mb` is that row's alone.
            let rows: &[&str] = &[
                "cantilever --res 1",
                "cantilever --res 2",
                "cantilever --res 4",
                "cantilever --res 8",
                "cantilever --res 4 --mass consistent",
                "cantilever --res 4 --model corotational",
                "cantilever --res 4 --solver cg --tol 1e-12",
                "step --shape torus --tets 10000 --steps 100",
                "step --shape torus --tets 10000 --steps 100 --ordering amd",
                "step --shape torus --tets 10000 --steps 100 --ordering nd",
                "step --shape torus --tets 10000 --steps 100 --mass consistent",
                "step --shape torus --tets 10000 --steps 100 --model corotational",
                "step --shape torus --tets 10000 --steps 100 --model corotational --spin 3",
                "step --shape torus --tets 10000 --solver cg",
                "step --shape torus --tets 10000 --model corotational --solver cg",
                "step --shape box --tets 10000 --steps 100",
                "step --shape sphere --tets 10000 --steps 100",
                "step --shape torus --tets 100000 --steps 10",
                "step --shape torus --tets 100000 --steps 10 --ordering amd",
                "step --shape torus --tets 100000 --steps 10 --ordering nd",
                "step --shape torus --tets 100000 --model corotational --steps 10",
                "step --shape torus --tets 500000 --steps 3",
                "mesh --shape torus --tets 500000",
                "mesh --surface assets/trefoil.obj --tets 100000",
                "notched_bar --res 4",
                "notched_bar --res 6",
                "wall --res 2",
                "wall --res 3",
                "explode --shape box --tets 10000 --max-cracks 1024",
                "explode --shape sphere --tets 10000 --max-cracks 256",
                "explode --surface assets/trefoil.obj --tets 10000 --max-cracks 256",
            ];
            let exe = std::env::current_exe().expect("own path");
            for row in rows {
                eprintln!("bench {row}");
                match std::process::Command::new(&exe).args(row.split_whitespace()).output() {
                    Ok(out) if out.status.success() => print!("{}", String::from_utf8_lossy(&out.stdout)),
                    Ok(out) => eprintln!("  failed: {}", String::from_utf8_lossy(&out.stderr)),
                    Err(e) => eprintln!("  could not run: {e}"),
                }
            }
        }
        other => {
            eprintln!("unknown scenario {other:?}");
            std::process::exit(2);
        }
    }
}
