//! The ray-tracing pass in Bevy's renderer: a camera with [`FractureRayTracing`] has
//! every simulated body (and fragment) ray traced by `shaders/trace.wgsl` after the
//! main pass, and the result composited over the rasterised scene by depth
//! (`shaders/composite.wgsl`), before tonemapping.
//!
//! Per frame: the bodies' deformed surfaces are extracted ([`SimBody`] positions, with
//! each triangle's crack flag choosing between the [`FractureAppearance`]'s surface
//! and interior materials); in `Render`'s prepare step the scene is packed — one BVH
//! per body, kept while its triangles stay the same and refitted as it deforms (a new
//! fragment or a topology change builds a new one), under a top level over the bodies
//! rebuilt each frame — and uploaded; in `Core3d` the three
//! compute passes run (irradiance samples, their clusters, pixels) and a fullscreen
//! pass writes the traced pixels that are nearer than the rasterised ones.
//!
//! Requirements and fallbacks: the camera gets `Msaa::Off` and a depth texture that can
//! be sampled (set when the component is added); a camera that still renders with MSAA
//! is skipped with a warning, as is everything when the shaders fail to compile. With
//! no bodies the pass writes nothing. Only the fracture bodies are in the traced scene:
//! other scene geometry is not seen in their reflections, refractions or shadows.

use bevy::app::{App, Plugin};
use bevy::camera::{Camera3d, Camera3dDepthTextureUsage};
use bevy::core_pipeline::{Core3d, Core3dSystems, FullscreenShader};
use bevy::ecs::prelude::*;
use bevy::math::{Mat4, Vec3};
use bevy::platform::collections::HashMap;
use bevy::render::extract_component::{ExtractComponent, ExtractComponentPlugin};
use bevy::render::render_resource::binding_types::{
    storage_buffer_read_only_sized, storage_buffer_sized, texture_depth_2d,
};
use bevy::render::render_resource::{
    BindGroup, BindGroupEntries, BindGroupEntry, BindGroupLayoutDescriptor, BindGroupLayoutEntries,
    BufferInitDescriptor, BufferUsages, CachedComputePipelineId, CachedPipelineState, CachedRenderPipelineId,
    ColorTargetState, ColorWrites, ComputePassDescriptor, ComputePipelineDescriptor, FragmentState, LoadOp, Operations,
    PipelineCache, RenderPassColorAttachment, RenderPassDescriptor, RenderPipelineDescriptor, ShaderStages, StoreOp,
    TextureFormat, TextureUsages,
};
use bevy::render::renderer::{RenderContext, RenderDevice, ViewQuery};
use bevy::render::view::{ExtractedView, Msaa, ViewDepthTexture, ViewTarget};
use bevy::render::{Extract, ExtractSchedule, Render, RenderApp, RenderStartup, RenderSystems};

use super::gpu::{COMPOSITE_SHADER, FractureShadersPlugin, TRACE_ENTRY_POINTS, TRACE_SHADER, trace_buffers};
use super::tracer::packed_params;
use super::{BvhCache, Camera, DirectionalLight, RenderScene, SurfaceMaterial, TraceSettings};
use crate::plugin::{Fragment, SimBody};
use crate::sim::Body;

/// Opts a 3D camera into the ray-traced fracture pass, with its settings.
#[derive(Component, Clone, Debug, PartialEq, ExtractComponent)]
pub struct FractureRayTracing {
    /// Samples per pixel, random seed, the specular knobs (d_t, d_max, P_s, depth
    /// limit) and the subsurface gather's θ. Defaults: 4 spp, d_t 2, d_max 8,
    /// P_s 0.5, θ 0.3.
    pub settings: TraceSettings,
    /// The distant light of the traced scene. Default: from above-front-left,
    /// irradiance 3 (linear RGB, the unit the camera's exposure reads).
    pub light: DirectionalLight,
    /// Radiance of the environment the traced rays escape to, linear RGB. Default a
    /// dim blue-grey sky (0.12, 0.14, 0.18).
    pub environment: [f64; 3],
}

impl Default for FractureRayTracing {
    fn default() -> Self {
        let l = Vec3::new(-0.5, 1.0, 0.6).normalize();
        Self {
            settings: TraceSettings::default(),
            light: DirectionalLight {
                direction: [l.x as f64, l.y as f64, l.z as f64],
                irradiance: [3.0, 2.9, 2.7],
            },
            environment: [0.12, 0.14, 0.18],
        }
    }
}

/// How a body is ray traced: its surface's material, and its interior's (drawn on
/// its crack faces). Fragments take their parent's when they break off. A body without
/// one is drawn as diffuse grey (albedo 0.8).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct FractureAppearance {
    /// The material of the original surface.
    pub surface: SurfaceMaterial,
    /// The material inside, drawn on crack faces.
    pub interior: SurfaceMaterial,
}

impl FractureAppearance {
    /// The same material outside and in.
    pub fn uniform(material: SurfaceMaterial) -> Self {
        Self {
            surface: material,
            interior: material,
        }
    }
}

impl Default for FractureAppearance {
    fn default() -> Self {
        Self::uniform(SurfaceMaterial::Diffuse { albedo: [0.8; 3] })
    }
}

/// The scene the pass traces: every body's deformed surface with its appearance.
pub fn scene_from_bodies<'a>(
    bodies: impl IntoIterator<Item = (&'a Body, FractureAppearance)>,
    light: DirectionalLight,
    environment: [f64; 3],
) -> RenderScene {
    let mut scene = RenderScene::new(light, environment);
    for (body, look) in bodies {
        scene.add_simulated_body(None, body, look.surface, look.interior);
    }
    scene
}

/// The tracer's pinhole camera for a Bevy view: its position and orientation
/// (`world_from_view`) and its perspective projection (`clip_from_view`, vertical
/// field of view from its `[1][1]` entry), `width` × `height` pixels.
pub fn camera_from_view(world_from_view: &Mat4, clip_from_view: &Mat4, width: u32, height: u32) -> Camera {
    let eye = world_from_view.w_axis.truncate();
    let forward = -world_from_view.z_axis.truncate().normalize();
    let up = world_from_view.y_axis.truncate().normalize();
    let fov = 2.0 * (1.0 / clip_from_view.y_axis.y).atan();
    let d = |v: Vec3| [v.x as f64, v.y as f64, v.z as f64];
    Camera {
        eye: d(eye),
        target: d(eye + forward),
        up: d(up),
        vertical_fov_deg: (fov as f64).to_degrees(),
        width,
        height,
    }
}

/// Adds the ray-traced fracture pass to Bevy's renderer (needs `RenderPlugin` and the
/// core pipeline, as in `DefaultPlugins`; without a renderer it does nothing).
pub struct FractureRayTracingPlugin;

impl Plugin for FractureRayTracingPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<FractureShadersPlugin>() {
            app.add_plugins(FractureShadersPlugin);
        }
        app.add_plugins(ExtractComponentPlugin::<FractureRayTracing>::default())
            .add_observer(prepare_camera)
            .add_observer(inherit_appearance);
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
            return;
        };
        render_app
            .init_resource::<ExtractedBodies>()
            .add_systems(RenderStartup, init_pipelines)
            .add_systems(ExtractSchedule, extract_bodies)
            .add_systems(Render, prepare_views.in_set(RenderSystems::PrepareBindGroups))
            .add_systems(Core3d, trace_and_composite.in_set(Core3dSystems::EarlyPostProcess));
    }
}

/// A traced camera renders without MSAA and keeps a depth texture it can sample.
fn prepare_camera(add: On<Add, FractureRayTracing>, mut cameras: Query<&mut Camera3d>, mut commands: Commands) {
    if let Ok(mut camera) = cameras.get_mut(add.entity) {
        let usage = TextureUsages::from(camera.depth_texture_usages) | TextureUsages::TEXTURE_BINDING;
        camera.depth_texture_usages = Camera3dDepthTextureUsage::from(usage);
    }
    commands.entity(add.entity).insert(Msaa::Off);
}

/// A fragment is drawn like the body it broke off.
fn inherit_appearance(
    add: On<Add, Fragment>,
    fragments: Query<&Fragment>,
    looks: Query<&FractureAppearance>,
    mut commands: Commands,
) {
    if let Ok(fragment) = fragments.get(add.entity)
        && let Ok(look) = looks.get(fragment.parent)
    {
        commands.entity(add.entity).insert(*look);
    }
}

/// The bodies of this frame, extracted for the pass (each keyed by its entity; each
/// view sets its own light and sky).
#[derive(Resource, Default)]
struct ExtractedBodies(Option<RenderScene>);

fn extract_bodies(
    mut extracted: ResMut<ExtractedBodies>,
    bodies: Extract<Query<(Entity, &SimBody, Option<&FractureAppearance>)>>,
    cameras: Extract<Query<(), With<FractureRayTracing>>>,
) {
    extracted.0 = None;
    if cameras.is_empty() {
        return;
    }
    let mut scene = RenderScene::new(FractureRayTracing::default().light, [0.0; 3]);
    for (entity, sim, look) in &bodies {
        let look = look.copied().unwrap_or_default();
        scene.add_simulated_body(Some(entity.to_bits()), &sim.0, look.surface, look.interior);
    }
    extracted.0 = (scene.triangle_count() > 0).then_some(scene);
}

#[derive(Resource)]
struct PassPipelines {
    compute_layout: BindGroupLayoutDescriptor,
    composite_layout: BindGroupLayoutDescriptor,
    passes: [CachedComputePipelineId; 3],
    composite: HashMap<TextureFormat, CachedRenderPipelineId>,
    fullscreen: FullscreenShader,
}

fn init_pipelines(mut commands: Commands, pipeline_cache: Res<PipelineCache>, fullscreen: Res<FullscreenShader>) {
    let entries: Vec<_> = (0..8)
        .map(|i| {
            let entry = if i >= 6 {
                storage_buffer_sized(false, None)
            } else {
                storage_buffer_read_only_sized(false, None)
            };
            entry.build(i, ShaderStages::COMPUTE)
        })
        .collect();
    let compute_layout = BindGroupLayoutDescriptor::new("bevy_fracture_trace", &entries);
    let passes = TRACE_ENTRY_POINTS.map(|entry| {
        pipeline_cache.queue_compute_pipeline(ComputePipelineDescriptor {
            label: Some(format!("bevy_fracture_{entry}").into()),
            layout: vec![compute_layout.clone()],
            shader: TRACE_SHADER,
            entry_point: Some(entry.into()),
            ..Default::default()
        })
    });
    let composite_layout = BindGroupLayoutDescriptor::new(
        "bevy_fracture_composite",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::FRAGMENT,
            (
                storage_buffer_read_only_sized(false, None),
                texture_depth_2d(),
                storage_buffer_read_only_sized(false, None),
            ),
        ),
    );
    commands.insert_resource(PassPipelines {
        compute_layout,
        composite_layout,
        passes,
        composite: HashMap::default(),
        fullscreen: fullscreen.clone(),
    });
}

/// One traced view's buffers, bind groups and dispatch sizes.
#[derive(Component)]
struct TracedView {
    compute: BindGroup,
    composite: BindGroup,
    composite_pipeline: CachedRenderPipelineId,
    groups: [[u32; 3]; 3],
}

/// The BVH shapes of the bodies seen last frame.
#[derive(Default)]
struct PassBvhCache(BvhCache);

/// The traced views, with what preparing them needs.
type TracedViews<'w, 's> = Query<
    'w,
    's,
    (
        Entity,
        &'static ExtractedView,
        &'static FractureRayTracing,
        &'static ViewTarget,
        Option<&'static ViewDepthTexture>,
        &'static Msaa,
    ),
>;

#[allow(clippy::too_many_arguments)]
fn prepare_views(
    mut commands: Commands,
    views: TracedViews,
    bodies: Res<ExtractedBodies>,
    pipelines: Option<ResMut<PassPipelines>>,
    pipeline_cache: Res<PipelineCache>,
    render_device: Res<RenderDevice>,
    mut cache: Local<PassBvhCache>,
    mut warned: Local<bool>,
    mut failed: Local<bool>,
) {
    let Some(mut pipelines) = pipelines else {
        return;
    };
    // An adapter that cannot run the shaders (too few storage buffers per stage, say)
    // gets a warning and the rasterised scene.
    for &id in &pipelines.passes {
        if let CachedPipelineState::Err(e) = pipeline_cache.get_compute_pipeline_state(id) {
            if !*failed {
                bevy::log::warn!("bevy_fracture: the ray-tracing pass cannot run on this adapter: {e}");
                *failed = true;
            }
            return;
        }
    }
    for (entity, view, tracing, target, depth, msaa) in &views {
        commands.entity(entity).remove::<TracedView>();
        let Some(depth) = depth else {
            continue;
        };
        if msaa.samples() > 1 || !depth.texture.usage().contains(TextureUsages::TEXTURE_BINDING) {
            if !*warned {
                bevy::log::warn!(
                    "bevy_fracture: a ray-traced camera renders with MSAA; the pass needs Msaa::Off and skips it"
                );
                *warned = true;
            }
            continue;
        }
        let Some(extracted) = &bodies.0 else {
            continue;
        };
        let (width, height) = (view.viewport.z, view.viewport.w);
        if width == 0 || height == 0 {
            continue;
        }
        let mut scene = extracted.clone();
        scene.light = tracing.light;
        scene.environment = tracing.environment;
        // Bodies keep their BVH's shape while their triangles stay the same (refitted
        // as they deform); new fragments and changed topology get a new one.
        let packed = scene.packed_with(&mut cache.0);
        let world_from_view = view.world_from_view.to_matrix();
        let camera = camera_from_view(&world_from_view, &view.clip_from_view, width, height);
        let mut params = packed_params(&scene, &camera, &tracing.settings, &packed);
        let clip_from_world = view
            .clip_from_world
            .unwrap_or(view.clip_from_view * world_from_view.inverse());
        params[10][0] = 1;
        for (k, column) in clip_from_world.to_cols_array_2d().iter().enumerate() {
            params[11 + k] = column.map(f32::to_bits);
        }
        let (bytes, groups) = trace_buffers(&packed, &params, width, height);
        let buffer = |label: &'static str, bytes: &[u8]| {
            render_device.create_buffer_with_data(&BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage: BufferUsages::STORAGE,
            })
        };
        let buffers = bytes.map(|b| buffer("bevy_fracture_trace", &b));
        let size = buffer(
            "bevy_fracture_size",
            &[width, height, 0, 0].map(u32::to_le_bytes).concat(),
        );
        let entries: Vec<BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        let compute = render_device.create_bind_group(
            "bevy_fracture_trace",
            &pipeline_cache.get_bind_group_layout(&pipelines.compute_layout),
            &entries,
        );
        let composite = render_device.create_bind_group(
            "bevy_fracture_composite",
            &pipeline_cache.get_bind_group_layout(&pipelines.composite_layout),
            &BindGroupEntries::sequential((buffers[7].as_entire_binding(), depth.view(), size.as_entire_binding())),
        );
        let format = target.main_texture_format();
        let layout = pipelines.composite_layout.clone();
        let vertex = pipelines.fullscreen.to_vertex_state();
        let composite_pipeline = *pipelines.composite.entry(format).or_insert_with(|| {
            pipeline_cache.queue_render_pipeline(RenderPipelineDescriptor {
                label: Some("bevy_fracture_composite".into()),
                layout: vec![layout],
                vertex,
                fragment: Some(FragmentState {
                    shader: COMPOSITE_SHADER,
                    entry_point: Some("composite".into()),
                    targets: vec![Some(ColorTargetState {
                        format,
                        blend: None,
                        write_mask: ColorWrites::ALL,
                    })],
                    ..Default::default()
                }),
                ..Default::default()
            })
        });
        commands.entity(entity).insert(TracedView {
            compute,
            composite,
            composite_pipeline,
            groups,
        });
    }
}

fn trace_and_composite(
    view: ViewQuery<(&ViewTarget, &TracedView)>,
    pipelines: Option<Res<PassPipelines>>,
    pipeline_cache: Res<PipelineCache>,
    mut ctx: RenderContext,
) {
    let (target, traced) = view.into_inner();
    let Some(pipelines) = pipelines else {
        return;
    };
    let Some(compute): Option<Vec<_>> = pipelines
        .passes
        .iter()
        .map(|&id| pipeline_cache.get_compute_pipeline(id))
        .collect()
    else {
        return;
    };
    let Some(composite) = pipeline_cache.get_render_pipeline(traced.composite_pipeline) else {
        return;
    };
    {
        let mut pass = ctx.command_encoder().begin_compute_pass(&ComputePassDescriptor {
            label: Some("bevy_fracture_trace"),
            ..Default::default()
        });
        pass.set_bind_group(0, &traced.compute, &[]);
        for (pipeline, groups) in compute.into_iter().zip(traced.groups) {
            pass.set_pipeline(pipeline);
            pass.dispatch_workgroups(groups[0], groups[1], groups[2]);
        }
    }
    let mut pass = ctx.command_encoder().begin_render_pass(&RenderPassDescriptor {
        label: Some("bevy_fracture_composite"),
        color_attachments: &[Some(RenderPassColorAttachment {
            view: target.main_texture_view(),
            depth_slice: None,
            resolve_target: None,
            ops: Operations {
                load: LoadOp::Load,
                store: StoreOp::Store,
            },
        })],
        ..Default::default()
    });
    pass.set_pipeline(composite);
    pass.set_bind_group(0, &traced.composite, &[]);
    pass.draw(0..3, 0..1);
}
