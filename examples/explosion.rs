//! A body blown apart from inside (the paper's Figs. 4–7): a closed OBJ surface is
//! tetrahedralised with the surface embedded, a blast at its centre sets it flying
//! outward, and it cracks into fragments — each a body of its own entity — that fly
//! apart under gravity.
//!
//! `cargo run --release --features viewer --example explosion [-- --surface FILE.obj
//! --tets N --impulse I]` opens a window when there is a display (in slow motion, a
//! tenth of real time; the blast goes off after 50 ms); otherwise it runs headless
//! for 0.2 s of simulated time (`--steps K` of 1 ms) or until `--budget S` seconds of
//! compute are spent (default 300: the default blast's later steps take seconds
//! each on a small machine), prints what broke and when, and writes every
//! fragment's surface to `demo-output/explosion.obj`. `--surface box` blows up a box
//! drawn by its own faces.
//!
//! Defaults: `assets/trefoil.obj` at 20 000 tetrahedra, a blast of 20 m/s × the
//! body's mass (N·s) over 1.5 × its half-size, a brittle ceramic-like material
//! (E = 100 MPa, ν = 0.25, ρ = 2000 kg/m³, mean strength 100 kPa with a Weibull spread
//! of modulus 6), 1 ms steps.

use bevy::prelude::*;
use bevy_fracture::prelude::*;
use bevy_fracture::sim::Vec3 as SimVec3;
use bevy_fracture::sim::fracture::{CrackCriterion, StrengthSpread};
use bevy_fracture::sim::mesh::{Resolution, box_lattice, read_obj_surface, tetrahedralize_surface};

mod common;

/// What the command line asked for.
#[derive(Resource, Clone)]
struct Scene {
    surface: Option<String>,
    tets: usize,
    impulse_per_kg: f32,
    /// Headless: 1 ms steps to run, and the compute time after which it stops, s.
    steps: usize,
    budget_s: f64,
}

impl Scene {
    fn from_args() -> Self {
        let args: Vec<String> = std::env::args().collect();
        let value = |key: &str| {
            args.iter()
                .position(|a| a == key)
                .and_then(|i| args.get(i + 1))
                .cloned()
        };
        let surface = match value("--surface") {
            Some(s) if s == "box" => None,
            Some(s) => Some(s),
            None => Some("assets/trefoil.obj".to_string()),
        };
        Self {
            surface,
            tets: value("--tets").and_then(|v| v.parse().ok()).unwrap_or(20_000),
            impulse_per_kg: value("--impulse").and_then(|v| v.parse().ok()).unwrap_or(20.0),
            steps: value("--steps").and_then(|v| v.parse().ok()).unwrap_or(200),
            budget_s: value("--budget").and_then(|v| v.parse().ok()).unwrap_or(300.0),
        }
    }

    /// The body: the OBJ surface tetrahedralised, or (`--surface box`) a box drawn by
    /// its own faces.
    fn body(&self) -> FracturableBody {
        let mesh = match &self.surface {
            None => {
                let n = ((self.tets as f64 / 6.0).cbrt().round() as usize).max(2);
                box_lattice(SimVec3::repeat(-0.3), SimVec3::repeat(0.3), [n, n, n]).expect("valid box")
            }
            Some(path) => {
                let bytes = std::fs::read(path).unwrap_or_else(|e| {
                    eprintln!("cannot read {path}: {e}");
                    std::process::exit(1)
                });
                let surface = read_obj_surface(&bytes).unwrap_or_else(|e| {
                    eprintln!("{path}: {e}");
                    std::process::exit(1)
                });
                tetrahedralize_surface(&surface, Resolution::TargetTets(self.tets)).unwrap_or_else(|e| {
                    eprintln!("{path} could not be meshed: {e}");
                    std::process::exit(1)
                })
            }
        };
        let material = ElasticMaterial::new(1e8, 0.25, 2000.0).with_fracture_stress(1e5);
        FracturableBody::new(mesh, material)
    }
}

fn settings() -> FractureSettings {
    FractureSettings {
        crack: CrackCriterion {
            spread: StrengthSpread::Weibull { modulus: 6.0, seed: 1 },
            max_cracks_per_step: 256,
            ..default()
        },
        ..default()
    }
}

/// The blast: at the body's centre of mass, over 1.5 × its half-size.
fn blast(body: Entity, sim: &Body, impulse_per_kg: f32) -> Explode {
    let c = sim.center_of_mass();
    let (lo, hi) = sim.mesh().bounds();
    Explode {
        body,
        center: Vec3::new(c.x as f32, c.y as f32, c.z as f32),
        radius: 0.75 * (hi - lo).max() as f32,
        strength: BlastStrength::Impulse(impulse_per_kg * sim.total_mass() as f32),
    }
}

fn main() {
    #[cfg(feature = "viewer")]
    common::run(windowed::run, headless);
    #[cfg(not(feature = "viewer"))]
    common::run(headless, headless);
}

fn headless() {
    let scene = Scene::from_args();
    let mut app = common::headless_app(settings(), 1000.0);
    let t = std::time::Instant::now();
    let e = app.world_mut().spawn(scene.body()).id();
    eprintln!(
        "{}: {} tetrahedra, made in {:.2} s",
        scene.surface.as_deref().unwrap_or("box"),
        app.world().get::<SimBody>(e).expect("the body").0.mesh().tet_count(),
        t.elapsed().as_secs_f64()
    );
    let sim = &app.world().get::<SimBody>(e).expect("the body").0;
    let (mass, volume) = (sim.total_mass(), sim.mesh().material_volume());
    let explode = blast(e, sim, scene.impulse_per_kg);
    app.world_mut().write_message(explode);
    let mut splits = app.world().resource::<Messages<FragmentSplit>>().get_cursor();
    let mut cracks = app.world().resource::<Messages<CrackOpened>>().get_cursor();
    let (mut fragments, mut cracked, mut area) = (0, 0, 0.0);
    let t = std::time::Instant::now();
    let mut simulated = 0;
    for step in 0..scene.steps {
        if t.elapsed().as_secs_f64() > scene.budget_s {
            eprintln!(
                "stopped at t = {step} ms: the {:.0} s compute budget is spent (--budget S, --steps K)",
                scene.budget_s
            );
            break;
        }
        app.update();
        simulated = step + 1;
        let world = app.world();
        let new = splits.read(world.resource::<Messages<FragmentSplit>>()).count();
        for c in cracks.read(world.resource::<Messages<CrackOpened>>()) {
            cracked += c.elements.len();
            area += c.area;
        }
        fragments += new;
        if new > 0 {
            eprintln!("t = {:3} ms: {new} fragments broke off ({fragments} so far)", step + 1);
        }
    }
    let wall = t.elapsed().as_secs_f64();
    let world = app.world_mut();
    let mut bodies = world.query::<(&SimBody, &FractureMesh, &Transform)>();
    let (mut total_mass, mut total_volume, mut closed, mut count, mut void) = (0.0, 0.0, 0, 0, 0);
    let mut obj = String::new();
    let mut offset = 0;
    let meshes = world.resource::<Assets<Mesh>>();
    for (sim, handle, t) in bodies.iter(world) {
        let b = &sim.0;
        total_mass += b.total_mass();
        total_volume += b.mesh().material_volume();
        count += 1;
        if b.mesh().surface().triangles.is_empty() {
            void += 1; // only elements the surface misses: nothing to draw
        } else {
            closed += b.enclosed_volume().is_ok() as usize;
        }
        if let Some(mesh) = meshes.get(&handle.0) {
            // One OBJ of all fragments: renumber each one's vertices after the last.
            let part = common::to_obj(mesh, t.translation);
            let vertices = part.lines().filter(|l| l.starts_with("v ")).count();
            for line in part.lines() {
                if let Some(f) = line.strip_prefix("f ") {
                    let idx: Vec<usize> = f.split(' ').filter_map(|i| i.parse().ok()).collect();
                    obj.push_str(&format!(
                        "f {} {} {}\n",
                        idx[0] + offset,
                        idx[1] + offset,
                        idx[2] + offset
                    ));
                } else if line.starts_with("v ") {
                    obj.push_str(line);
                    obj.push('\n');
                }
            }
            offset += vertices;
        }
    }
    eprintln!(
        "after {simulated} ms ({wall:.1} s of compute): {count} bodies, {cracked} elements cracked, {area:.3} m² of crack; \
         {closed} of {} surfaces closed ({void} void shards without one); mass {:+.1e} and volume {:+.1e} \
         relative to the start",
        count - void,
        (total_mass - mass) / mass,
        (total_volume - volume) / volume
    );
    let path = common::output_dir().join("explosion.obj");
    match std::fs::write(&path, obj) {
        Ok(()) => eprintln!("wrote {}", std::fs::canonicalize(&path).unwrap_or(path).display()),
        Err(e) => eprintln!("cannot write {}: {e}", path.display()),
    }
}

#[cfg(feature = "viewer")]
mod windowed {
    use super::*;

    /// The material every fragment is drawn with.
    #[derive(Resource)]
    struct Look(Handle<StandardMaterial>);

    pub fn run() {
        App::new()
            .add_plugins((DefaultPlugins, FracturePlugins::default()))
            .insert_resource(settings())
            .insert_resource(Scene::from_args())
            .insert_resource(Time::<Fixed>::from_hz(500.0))
            .add_systems(Startup, (setup, slow_motion))
            .add_systems(FixedUpdate, detonate.before(FractureSystems::Sync))
            .add_observer(|split: On<FragmentSplit>, look: Res<Look>, mut commands: Commands| {
                commands.entity(split.entity).insert(MeshMaterial3d(look.0.clone()));
            })
            .run();
    }

    fn setup(mut commands: Commands, scene: Res<Scene>, mut materials: ResMut<Assets<StandardMaterial>>) {
        common::spawn_camera_and_light(&mut commands, Vec3::new(2.0, 1.2, 2.5), Vec3::ZERO);
        let look = materials.add(StandardMaterial {
            base_color: Color::srgb(0.85, 0.8, 0.7),
            ..default()
        });
        commands.spawn((scene.body(), Transform::default(), MeshMaterial3d(look.clone())));
        commands.insert_resource(Look(look));
    }

    /// A tenth of real time: the fragments fly at tens of metres per second.
    fn slow_motion(mut time: ResMut<Time<Virtual>>) {
        time.set_relative_speed(0.1);
    }

    /// Sets the blast off after 50 ms (half a second in slow motion).
    fn detonate(
        time: Res<Time<Fixed>>,
        scene: Res<Scene>,
        bodies: Query<(Entity, &SimBody), With<FracturableBody>>,
        mut blasts: MessageWriter<Explode>,
        mut done: Local<bool>,
    ) {
        if *done || time.elapsed_secs() < 0.05 {
            return;
        }
        for (e, sim) in &bodies {
            blasts.write(blast(e, &sim.0, scene.impulse_per_kg));
        }
        *done = true;
    }
}
