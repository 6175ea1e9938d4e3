//! A glass torus dropped on the ground shatters (the paper's Fig. 1): the contact
//! impulse of the landing, solved inside the implicit step against rapier's ground
//! collider and analysed over the impact's own duration (`ContactSettings::impact`),
//! overstresses the glass where it lands and the crack runs through it.
//!
//! `cargo run --release --features viewer --example torus_shatter` opens a window when
//! there is a display; otherwise it runs headless and reports what happened.
//! Options: `--tets N` (default 10000), `--height M` (default 1, as in the glass torus
//! test; a ring cracked once stays one body, and from 1.5 m the crack pattern, which
//! moves with round-off, has left one body or three), `--material
//! glass|ceramic|tough|soft`.

use bevy::prelude::*;
use bevy_fracture::prelude::*;

mod common;

struct Options {
    tets: usize,
    height: f64,
    material: String,
}

fn options() -> Options {
    let args: Vec<String> = std::env::args().collect();
    let value = |key: &str| {
        args.iter()
            .position(|a| a == key)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    Options {
        tets: value("--tets").and_then(|v| v.parse().ok()).unwrap_or(10_000),
        height: value("--height").and_then(|v| v.parse().ok()).unwrap_or(1.0),
        material: value("--material").unwrap_or_else(|| "glass".into()),
    }
}

fn main() {
    #[cfg(feature = "viewer")]
    common::run(windowed::run, headless);
    #[cfg(not(feature = "viewer"))]
    common::run(headless, headless);
}

fn headless() {
    let o = options();
    let (mut app, _) = common::torus_drop::app(o.tets, o.height, common::torus_drop::material(&o.material), 60.0);
    let mut cracks = app.world().resource::<Messages<CrackOpened>>().get_cursor();
    let mut first_crack = None;
    let started = std::time::Instant::now();
    // The lowest surface point of any piece simulated as FEM, over the run.
    let mut lowest = f64::INFINITY;
    for step in 0..180 {
        app.update();
        lowest = lowest.min(common::torus_drop::lowest_fem_point(app.world_mut()));
        let world = app.world();
        let cracked: usize = cracks
            .read(world.resource::<Messages<CrackOpened>>())
            .map(|c| c.elements.len())
            .sum();
        if cracked > 0 && first_crack.is_none() {
            first_crack = Some((step + 1) as f64 / 60.0);
        }
    }
    let world = app.world_mut();
    let fem = world.query::<&SimBody>().iter(world).count();
    // Pieces at rest are handed to rapier as rigid bodies.
    let rigid = world.query::<&RigidFragment>().iter(world).count();
    match first_crack {
        Some(t) => eprintln!(
            "the {} torus ({} tets) hit the ground and cracked at t = {t:.2} s: {} bodies after 3 s ({rigid} of them rigid)",
            o.material,
            o.tets,
            fem + rigid
        ),
        None => eprintln!("the {} torus ({} tets) did not break", o.material, o.tets),
    }
    eprintln!(
        "lowest surface point of an FEM piece over the run {:.2} mm (ground at 0); {:.1} s of compute",
        lowest * 1e3,
        started.elapsed().as_secs_f64()
    );
}

#[cfg(feature = "viewer")]
mod windowed {
    use bevy_rapier3d::prelude::*;

    use super::*;

    #[derive(Resource)]
    struct Look(Handle<StandardMaterial>);

    pub fn run() {
        let o = options();
        App::new()
            .add_plugins((
                DefaultPlugins,
                FracturePlugins::default(),
                RapierPhysicsPlugin::<NoUserData>::default().in_fixed_schedule(),
            ))
            .insert_resource(Time::<Fixed>::from_hz(60.0))
            .insert_non_send(o)
            .add_systems(Startup, setup)
            .add_observer(|split: On<FragmentSplit>, look: Res<Look>, mut commands: Commands| {
                commands.entity(split.entity).insert(MeshMaterial3d(look.0.clone()));
            })
            .run();
    }

    fn setup(
        mut commands: Commands,
        mut meshes: ResMut<Assets<Mesh>>,
        mut materials: ResMut<Assets<StandardMaterial>>,
        o: NonSend<Options>,
    ) {
        common::spawn_camera_and_light(&mut commands, Vec3::new(2.5, 1.5, 2.5), Vec3::new(0.0, 0.3, 0.0));
        commands.spawn((
            RigidBody::Fixed,
            Collider::cuboid(20.0, 0.5, 20.0),
            Transform::from_xyz(0.0, -0.5, 0.0),
            Mesh3d(meshes.add(Cuboid::new(40.0, 1.0, 40.0))),
            MeshMaterial3d(materials.add(StandardMaterial::from(Color::srgb(0.3, 0.32, 0.3)))),
        ));
        let look = materials.add(StandardMaterial {
            base_color: Color::srgba(0.75, 0.85, 0.9, 1.0),
            perceptual_roughness: 0.1,
            ..default()
        });
        commands.insert_resource(Look(look.clone()));
        commands.spawn((
            common::torus_drop::body(o.tets, o.height, common::torus_drop::material(&o.material)),
            MeshMaterial3d(look),
        ));
    }
}
