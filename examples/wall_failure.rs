//! An elastic wall fails under a large load (the paper's Fig. 2): a 2 m × 1 m × 0.1 m
//! wall clamped along its base is pushed over by a pressure rising to 6 kPa; it cracks
//! along its base, where the bending stress is largest, and comes away.
//!
//! `cargo run --release --features viewer --example wall_failure` opens a window when
//! there is a display; otherwise it runs headless, prints when and where it cracked,
//! and writes the broken wall's surface to `demo-output/wall_failure.obj`.

use bevy::prelude::*;
use bevy_fracture::prelude::*;
use bevy_fracture::sim::Vec3 as SimVec3;
use bevy_fracture::sim::mesh::box_lattice;

mod common;

const PRESSURE: f32 = 6e3; // Pa
const FACE_AREA: f32 = 2.0; // m²

fn wall() -> FracturableBody {
    let mesh = box_lattice(SimVec3::zeros(), SimVec3::new(2.0, 1.0, 0.1), [20, 10, 2]).expect("valid box");
    // A weak concrete: E = 1e8 Pa keeps the example's steps lively; d_max = 0.2 MPa.
    let material = ElasticMaterial::new(1e8, 0.2, 2400.0).with_fracture_stress(2e5);
    FracturableBody::new(mesh, material).with_pin(PinRegion::HalfSpace {
        point: Vec3::new(0.0, 1e-3, 0.0),
        normal: Vec3::Y,
    })
}

/// Pushes the wall over: a body force equal to the pressure on its face, ramped over
/// 0.1 s.
fn push(time: Res<Time<Fixed>>, walls: Query<Entity, With<SimBody>>, mut forces: MessageWriter<ApplyForce>) {
    let ramp = (time.elapsed_secs() / 0.1).min(1.0);
    for body in &walls {
        forces.write(ApplyForce {
            body,
            force: Vec3::new(0.0, 0.0, -PRESSURE * FACE_AREA * ramp),
            region: NodeRegion::All,
        });
    }
}

fn settings() -> FractureSettings {
    FractureSettings {
        gravity: Vec3::new(0.0, -9.81, 0.0),
        ..default()
    }
}

fn main() {
    #[cfg(feature = "viewer")]
    common::run(windowed::run, headless);
    #[cfg(not(feature = "viewer"))]
    common::run(headless, headless);
}

fn headless() {
    let mut app = common::headless_app(settings(), 1000.0);
    app.add_systems(FixedUpdate, push.before(FractureSystems::Sync));
    let e = app.world_mut().spawn(wall()).id();
    let mut first: Option<(f64, f64)> = None;
    let mut cursor = app.world().resource::<Messages<CrackOpened>>().get_cursor();
    for _ in 0..1000 {
        app.update();
        let world = app.world();
        let cracked: usize = cursor
            .read(world.resource::<Messages<CrackOpened>>())
            .map(|c| c.elements.len())
            .sum();
        if cracked > 0 && first.is_none() {
            let body = &world.get::<SimBody>(e).expect("the wall").0;
            let fracture = &world.get::<BodyFracture>(e).expect("breakable").0;
            let original = wall().mesh;
            let highest = original
                .tets()
                .iter()
                .filter(|t| fracture.cuts().pattern(t).iter().any(|&c| c))
                .map(|t| t.iter().map(|&n| original.nodes()[n as usize].y).sum::<f64>() / 4.0)
                .fold(0.0, f64::max);
            first = Some((body.time(), highest));
        }
    }
    let world = app.world_mut();
    let fragments = world.query::<&Fragment>().iter(world).count() + 1;
    let world = app.world();
    match first {
        Some((t, y)) => eprintln!(
            "the wall cracked at t = {t:.3} s, all first cracks below y = {y:.3} m (the base); {fragments} bodies after 1 s"
        ),
        None => eprintln!("the wall did not crack"),
    }
    let out = common::output_dir();
    if let (Some(handle), Some(t)) = (world.get::<FractureMesh>(e), world.get::<Transform>(e))
        && let Some(mesh) = world.resource::<Assets<Mesh>>().get(&handle.0)
    {
        let obj = common::to_obj(mesh, t.translation);
        let path = out.join("wall_failure.obj");
        if std::fs::write(&path, obj).is_ok() {
            eprintln!("wrote {}", std::fs::canonicalize(&path).unwrap_or(path).display());
        }
    }
}

#[cfg(feature = "viewer")]
mod windowed {
    use super::*;

    pub fn run() {
        App::new()
            .add_plugins((DefaultPlugins, FracturePlugins::default()))
            .insert_resource(settings())
            .insert_resource(Time::<Fixed>::from_hz(600.0))
            .add_systems(Startup, setup)
            .add_systems(FixedUpdate, push.before(FractureSystems::Sync))
            .run();
    }

    fn setup(mut commands: Commands, mut materials: ResMut<Assets<StandardMaterial>>) {
        common::spawn_camera_and_light(&mut commands, Vec3::new(3.0, 1.5, 3.5), Vec3::new(1.0, 0.5, 0.0));
        commands.spawn((
            wall(),
            Transform::default(),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color: Color::srgb(0.7, 0.7, 0.65),
                ..default()
            })),
        ));
    }
}
