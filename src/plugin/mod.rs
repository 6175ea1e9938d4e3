//! ECS glue only: components, settings, system sets, body creation and removal,
//! requests from the game, stepping and writeback. All physics lives in [`crate::sim`].

mod components;
mod loader;
#[cfg(feature = "rapier")]
pub mod rapier;
mod systems;
mod writeback;

use bevy::app::{App, FixedUpdate, Plugin, PluginGroup, PluginGroupBuilder};
use bevy::ecs::intern::Interned;
use bevy::ecs::schedule::ScheduleLabel;
use bevy::prelude::*;

pub use components::{
    ApplyForce, ApplyImpulse, BlastStrength, BodyFracture, BodyFrozen, CrackOpened, Explode, FracturableBody,
    FracturableBodyFromAsset, FractureMesh, FractureSettings, FractureTimings, Fragment, FragmentSplit, Frozen,
    NodeRegion, PinRegion, RelaxedTime, RestTime, RigidFragment, RigidifySettings, SimBody, Sleeping,
};
pub use loader::{TetMeshAsset, TetMeshLoadError, TetMeshLoader, TetMeshLoaderSettings};

/// The stages of one fracture step, chained in this order in the plugin's schedule
/// (`FixedUpdate` by default). Order your systems against them.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FractureSystems {
    /// Requests from the game (forces, impulses) are applied to the bodies. New bodies
    /// are created by an observer as soon as their component is added.
    Sync,
    /// Contact with the scene: with the `rapier` feature and bevy_rapier3d's plugin in
    /// the app, bodies are stepped against its colliders in `Solve` (the contact
    /// solve is part of the implicit step); this set is where the game orders systems
    /// that move colliders before it.
    Contact,
    /// The implicit Euler step of every body.
    Solve,
    /// Fracture: bodies with a finite fracture stress crack where overstressed.
    Fracture,
    /// Deformed surfaces written to their `Mesh` assets and `Transform`s.
    Writeback,
}

/// All of bevy_fracture's plugins. Add it to your app:
///
/// ```no_run
/// use bevy::prelude::*;
/// use bevy_fracture::prelude::*;
/// App::new().add_plugins((MinimalPlugins, FracturePlugins::default()));
/// ```
///
/// The simulation runs in `FixedUpdate` by default; [`FracturePlugins::new`] picks
/// another schedule. Each plugin of the group can be disabled or replaced.
pub struct FracturePlugins {
    schedule: Interned<dyn ScheduleLabel>,
}

impl Default for FracturePlugins {
    fn default() -> Self {
        Self::new(FixedUpdate)
    }
}

impl FracturePlugins {
    /// Runs the simulation in `schedule` (its `Time` delta is the step).
    pub fn new(schedule: impl ScheduleLabel) -> Self {
        Self {
            schedule: schedule.intern(),
        }
    }
}

impl PluginGroup for FracturePlugins {
    fn build(self) -> PluginGroupBuilder {
        let group = PluginGroupBuilder::start::<Self>()
            .add(FractureCorePlugin {
                schedule: self.schedule,
            })
            .add(FractureWritebackPlugin {
                schedule: self.schedule,
            });
        #[cfg(feature = "rapier")]
        let group = group.add(rapier::FractureRapierPlugin {
            schedule: self.schedule,
        });
        group
    }
}

/// Settings, system sets, body creation and removal, requests and the solve.
pub struct FractureCorePlugin {
    /// The schedule the simulation runs in.
    pub schedule: Interned<dyn ScheduleLabel>,
}

impl Plugin for FractureCorePlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<FractureSettings>()
            .init_resource::<FractureTimings>()
            .add_message::<ApplyForce>()
            .add_message::<ApplyImpulse>()
            .add_message::<BodyFrozen>()
            .add_message::<CrackOpened>()
            .add_message::<FragmentSplit>()
            .add_message::<Explode>()
            .configure_sets(
                self.schedule,
                (
                    FractureSystems::Sync,
                    FractureSystems::Contact,
                    FractureSystems::Solve,
                    FractureSystems::Fracture,
                    FractureSystems::Writeback,
                )
                    .chain(),
            )
            .add_observer(systems::create_body)
            .add_observer(systems::remove_body)
            .add_systems(
                self.schedule,
                (
                    systems::spawn_loaded_bodies,
                    systems::wake_on_settings_change,
                    systems::apply_requests,
                )
                    .chain()
                    .in_set(FractureSystems::Sync),
            )
            .add_systems(self.schedule, systems::step_bodies.in_set(FractureSystems::Solve))
            .add_systems(
                self.schedule,
                systems::fracture_bodies.in_set(FractureSystems::Fracture),
            );
    }

    fn finish(&self, app: &mut App) {
        // Mesh files load through the asset server when the game has one (checked here,
        // after every plugin is built, so the order of `add_plugins` does not matter).
        if app.world().contains_resource::<AssetServer>() && !app.world().contains_resource::<Assets<TetMeshAsset>>() {
            app.init_asset::<TetMeshAsset>().init_asset_loader::<TetMeshLoader>();
        }
    }
}

/// Writes each body's deformed surface into its `Mesh` asset and its centre of mass
/// into its `Transform`. Needs `Assets<Mesh>` (Bevy's `MeshPlugin`, part of
/// `DefaultPlugins`); without it only the `Transform` is written, with a warning.
pub struct FractureWritebackPlugin {
    /// The schedule the simulation runs in.
    pub schedule: Interned<dyn ScheduleLabel>,
}

impl Plugin for FractureWritebackPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(self.schedule, writeback::write_back.in_set(FractureSystems::Writeback));
    }

    fn finish(&self, app: &mut App) {
        if !app.world().contains_resource::<Assets<Mesh>>() {
            warn!(
                "bevy_fracture: no Assets<Mesh> (add MeshPlugin or DefaultPlugins); \
                 bodies are simulated and their Transforms written, but no meshes are drawn"
            );
        }
    }
}
