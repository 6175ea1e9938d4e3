//! A soft beam, clamped at one end, sags and swings under gravity: the foundation's
//! demo.
//!
//! `cargo run --release --features viewer --example demo` opens a window when there is
//! a display. Without a display (or without the `viewer` feature) it runs headless for
//! four simulated seconds and writes the deformed surface every 0.25 s as OBJ files,
//! plus the tip's trajectory as CSV, into `demo-output/`, and says so.

use std::fmt::Write as _;

use bevy::prelude::*;
use bevy_fracture::prelude::*;
use bevy_fracture::sim::Vec3 as SimVec3;

mod common;
use bevy_fracture::sim::mesh::box_lattice;

/// The beam: 2 m × 0.2 m × 0.2 m of a soft solid (E = 50 MPa), clamped at x = 0: it sags
/// about 12 cm and swings at about 1.8 Hz.
fn beam() -> FracturableBody {
    let mesh = box_lattice(SimVec3::zeros(), SimVec3::new(2.0, 0.2, 0.2), [40, 4, 4]).expect("valid box");
    FracturableBody::new(mesh, ElasticMaterial::new(5e7, 0.3, 1000.0)).with_pin(PinRegion::HalfSpace {
        point: Vec3::new(1e-3, 0.0, 0.0),
        normal: Vec3::X,
    })
}

fn settings() -> FractureSettings {
    // Large deflection: corotational elements keep the swinging beam's length.
    FractureSettings {
        model: ElementModel::Corotational,
        substeps: 2,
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
    let out = common::output_dir();
    let mut app = common::headless_app(settings(), 60.0);
    let e = app.world_mut().spawn((beam(), Transform::from_xyz(0.0, 1.0, 0.0))).id();
    let mut csv = String::from("time_s,tip_x_m,tip_y_m,tip_z_m,kinetic_j,elastic_j\n");
    let mut written = 0;
    for frame in 0..=240 {
        if frame > 0 {
            app.update();
        }
        let world = app.world();
        let (Some(sim), Some(handle), Some(t)) = (
            world.get::<SimBody>(e),
            world.get::<FractureMesh>(e),
            world.get::<Transform>(e),
        ) else {
            eprintln!("the body failed: {:?}", world.get::<Frozen>(e));
            std::process::exit(1);
        };
        let body = &sim.0;
        let tip = body.mesh().nodes_where(|p| p.x > 1.999);
        let p: SimVec3 = tip.iter().map(|&i| body.position(i as usize)).sum::<SimVec3>() / tip.len() as f64;
        let _ = writeln!(
            csv,
            "{:.4},{:.6},{:.6},{:.6},{:.6e},{:.6e}",
            body.time(),
            p.x,
            p.y,
            p.z,
            body.kinetic_energy(),
            body.elastic_energy()
        );
        if frame % 15 == 0 {
            let mesh = world
                .resource::<Assets<Mesh>>()
                .get(&handle.0)
                .expect("the body's mesh");
            let obj = common::to_obj(mesh, t.translation);
            let path = out.join(format!("beam_{frame:03}.obj"));
            if std::fs::write(&path, obj).is_ok() {
                written += 1;
            }
        }
    }
    let csv_path = out.join("tip.csv");
    std::fs::write(&csv_path, csv).expect("write the CSV");
    let body = &app.world().get::<SimBody>(e).unwrap().0;
    eprintln!(
        "headless: simulated {:.2} s of a {}-tetrahedron beam; wrote {written} OBJ frames and {} to {}/",
        body.time(),
        body.mesh().tet_count(),
        csv_path.display(),
        std::fs::canonicalize(&out).unwrap_or(out).display()
    );
}

#[cfg(feature = "viewer")]
mod windowed {
    use super::*;

    pub fn run() {
        App::new()
            .add_plugins((DefaultPlugins, FracturePlugins::default()))
            .insert_resource(settings())
            .add_systems(Startup, setup)
            .run();
    }

    fn setup(mut commands: Commands, mut materials: ResMut<Assets<StandardMaterial>>) {
        common::spawn_camera_and_light(&mut commands, Vec3::new(1.0, 1.2, 4.0), Vec3::new(1.0, 0.6, 0.0));
        commands.spawn((
            beam(),
            Transform::from_xyz(0.0, 1.0, 0.0),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color: Color::srgb(0.8, 0.35, 0.2),
                ..default()
            })),
        ));
    }
}
