//! The GPU side of rendering: the crate's WGSL shaders, embedded in the binary and
//! registered with Bevy's shader assets, and a device check that runs the WGSL BSSRDF
//! on the real render device and reads the results back.
//!
//! Everything here goes through Bevy's own renderer (its `wgpu` device, pipeline cache,
//! storage buffers and `Readback`), so what the check measures is what the pass uses.

use std::sync::{Arc, Mutex};

use bevy::app::{App, Plugin, PluginsState, Startup};
use bevy::asset::{Assets, Handle, RenderAssetUsages, uuid_handle};
use bevy::ecs::prelude::*;
use bevy::render::extract_resource::{ExtractResource, ExtractResourcePlugin};
use bevy::render::gpu_readback::{Readback, ReadbackComplete};
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::binding_types::{storage_buffer_read_only_sized, storage_buffer_sized};
use bevy::render::render_resource::{
    BindGroup, BindGroupEntry, BindGroupLayoutDescriptor, BufferUsages, CachedComputePipelineId, CachedPipelineState,
    ComputePassDescriptor, ComputePipelineDescriptor, PipelineCache, PollType, ShaderStages,
};
use bevy::render::renderer::{RenderContext, RenderDevice, RenderGraph, initialize_renderer};
use bevy::render::settings::{RenderCreation, WgpuSettings};
use bevy::render::storage::{GpuShaderBuffer, ShaderBuffer};
use bevy::render::{Render, RenderApp, RenderPlugin, RenderSystems};
use bevy::shader::Shader;

use super::bssrdf::{
    Dipole, diffuse_fresnel_reflectance, fresnel_reflectance, henyey_greenstein, refracted_cosine, single_scattering,
};
use super::tracer::{PackedScene, packed_params};
use super::{Camera, RenderScene, RenderedImage, TraceSettings};

/// `shaders/bssrdf.wgsl`, import path `bevy_fracture::bssrdf`: the BSSRDF of paper
/// §2.1, a function-for-function port of [`super::bssrdf`].
pub const BSSRDF_SHADER: Handle<Shader> = uuid_handle!("5b0c3f4e-3c53-4a1e-9a55-7f3e0d2b6a01");
/// `shaders/bssrdf_probe.wgsl`: evaluates every BSSRDF function over a list of inputs.
pub const BSSRDF_PROBE_SHADER: Handle<Shader> = uuid_handle!("5b0c3f4e-3c53-4a1e-9a55-7f3e0d2b6a02");

/// `shaders/trace.wgsl`: the ray tracer (irradiance samples, then pixels).
pub const TRACE_SHADER: Handle<Shader> = uuid_handle!("5b0c3f4e-3c53-4a1e-9a55-7f3e0d2b6a03");

/// `shaders/composite.wgsl`: the traced pixels over the rasterised scene, by depth.
pub const COMPOSITE_SHADER: Handle<Shader> = uuid_handle!("5b0c3f4e-3c53-4a1e-9a55-7f3e0d2b6a04");

/// Registers the crate's shaders (embedded with `include_str!`, never read from the
/// game's asset folder) with [`Assets<Shader>`]. Needs Bevy's `RenderPlugin` (or at
/// least the shader assets) first.
pub struct FractureShadersPlugin;

impl Plugin for FractureShadersPlugin {
    fn build(&self, app: &mut App) {
        let Some(mut shaders) = app.world_mut().get_resource_mut::<Assets<Shader>>() else {
            bevy::log::warn!("bevy_fracture: no shader assets (is RenderPlugin missing?); the GPU pass is off");
            return;
        };
        for (handle, source, path) in [
            (
                &BSSRDF_SHADER,
                include_str!("../../shaders/bssrdf.wgsl"),
                "bevy_fracture/shaders/bssrdf.wgsl",
            ),
            (
                &TRACE_SHADER,
                include_str!("../../shaders/trace.wgsl"),
                "bevy_fracture/shaders/trace.wgsl",
            ),
            (
                &COMPOSITE_SHADER,
                include_str!("../../shaders/composite.wgsl"),
                "bevy_fracture/shaders/composite.wgsl",
            ),
            (
                &BSSRDF_PROBE_SHADER,
                include_str!("../../shaders/bssrdf_probe.wgsl"),
                "bevy_fracture/shaders/bssrdf_probe.wgsl",
            ),
        ] {
            // Inserting at a fixed id cannot fail for a `Uuid` handle.
            let _ = shaders.insert(handle.id(), Shader::from_wgsl(source, path));
        }
    }
}

/// Why work could not run on the GPU.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DeviceError {
    /// No adapter: the machine has no GPU and no software Vulkan driver.
    #[error(
        "no GPU adapter found (on a machine without a GPU, install a software Vulkan driver such as Debian's mesa-vulkan-drivers)"
    )]
    NoAdapter,
    /// The compute pipeline failed to compile.
    #[error("the compute pipeline failed: {0}")]
    Pipeline(String),
    /// The device gave no results in time.
    #[error("the device returned no results within {0} frames")]
    Timeout(usize),
}

/// The inputs of one BSSRDF evaluation (lengths in one unit, coefficients in its
/// inverse).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BssrdfSample {
    /// Reduced scattering coefficient σ_s′, 1/length.
    pub sigma_s_prime: f32,
    /// Absorption coefficient σ_a, 1/length.
    pub sigma_a: f32,
    /// Relative index of refraction η.
    pub eta: f32,
    /// Distance between entry and exit points, length.
    pub r: f32,
    /// Cosine of the light direction to the normal (outside).
    pub cos_i: f32,
    /// Cosine of the view direction to the normal (outside).
    pub cos_o: f32,
    /// Cosine of the scattering angle (single scattering, phase function).
    pub cos_phase: f32,
    /// Mean cosine of the phase function.
    pub g: f32,
}

/// Every BSSRDF function's value for one [`BssrdfSample`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BssrdfValues {
    /// Fresnel reflectance entering (1 → η) at `cos_i`.
    pub fresnel_in: f64,
    /// Fresnel reflectance leaving (η → 1) at `cos_i`.
    pub fresnel_out: f64,
    /// Diffuse Fresnel reflectance F_dr(η).
    pub fdr: f64,
    /// The dipole's reduced albedo α′.
    pub albedo: f64,
    /// The dipole's σ_tr, 1/length.
    pub sigma_tr: f64,
    /// The dipole's z_r, length.
    pub z_r: f64,
    /// The dipole's z_v, length.
    pub z_v: f64,
    /// The dipole's boundary term A.
    pub a: f64,
    /// R_d(r), 1/length².
    pub rd: f64,
    /// Total diffuse reflectance (closed form).
    pub total_reflectance: f64,
    /// S_d(r, cos_i, cos_o), 1/(length² sr).
    pub sd: f64,
    /// Single scattering per unit irradiance, 1/sr (σ_s = σ_s′, σ_t = σ_s′ + σ_a).
    pub single_scattering: f64,
    /// Henyey–Greenstein phase function at `cos_phase`, 1/sr.
    pub phase: f64,
    /// Cosine of `cos_i`'s refracted ray.
    pub refracted_cos: f64,
    /// Diffuse reflectance within `r` of the point of entry.
    pub disk_reflectance: f64,
}

impl BssrdfValues {
    /// The names of the fields, in the order of [`BssrdfValues::to_array`].
    pub const NAMES: [&'static str; 15] = [
        "fresnel_in",
        "fresnel_out",
        "fdr",
        "albedo",
        "sigma_tr",
        "z_r",
        "z_v",
        "a",
        "rd",
        "total_reflectance",
        "sd",
        "single_scattering",
        "phase",
        "refracted_cos",
        "disk_reflectance",
    ];

    /// The Rust (f64) functions of [`super::bssrdf`] at `s`.
    pub fn reference(s: &BssrdfSample) -> Self {
        let f = |x: f32| x as f64;
        let (eta, cos_i, cos_o) = (f(s.eta), f(s.cos_i), f(s.cos_o));
        let d = Dipole::new(f(s.sigma_s_prime), f(s.sigma_a), eta);
        Self {
            fresnel_in: fresnel_reflectance(cos_i, 1.0, eta),
            fresnel_out: fresnel_reflectance(cos_i, eta, 1.0),
            fdr: diffuse_fresnel_reflectance(eta),
            albedo: d.albedo,
            sigma_tr: d.sigma_tr,
            z_r: d.z_r,
            z_v: d.z_v,
            a: d.a,
            rd: d.rd(f(s.r)),
            total_reflectance: d.total_reflectance(),
            sd: d.sd(f(s.r), cos_i, cos_o),
            single_scattering: single_scattering(
                f(s.sigma_s_prime),
                f(s.sigma_s_prime) + f(s.sigma_a),
                eta,
                cos_i,
                cos_o,
                f(s.cos_phase),
                f(s.g),
            ),
            phase: henyey_greenstein(f(s.cos_phase), f(s.g)),
            refracted_cos: refracted_cosine(cos_i, eta),
            disk_reflectance: d.disk_reflectance(f(s.r)),
        }
    }

    /// The values in the order of [`BssrdfValues::NAMES`].
    pub fn to_array(&self) -> [f64; 15] {
        [
            self.fresnel_in,
            self.fresnel_out,
            self.fdr,
            self.albedo,
            self.sigma_tr,
            self.z_r,
            self.z_v,
            self.a,
            self.rd,
            self.total_reflectance,
            self.sd,
            self.single_scattering,
            self.phase,
            self.refracted_cos,
            self.disk_reflectance,
        ]
    }

    fn from_device(v: &[f32]) -> Self {
        let f = |i: usize| v[i] as f64;
        Self {
            fresnel_in: f(0),
            fresnel_out: f(1),
            fdr: f(2),
            albedo: f(3),
            sigma_tr: f(4),
            z_r: f(5),
            z_v: f(6),
            a: f(7),
            rd: f(8),
            total_reflectance: f(9),
            sd: f(10),
            single_scattering: f(11),
            phase: f(12),
            refracted_cos: f(13),
            disk_reflectance: f(14),
        }
    }
}

/// Creates Bevy's render device the way `RenderPlugin` does, but returns
/// [`DeviceError::NoAdapter`] instead of panicking when there is none.
fn render_creation() -> Result<RenderCreation, DeviceError> {
    let settings = WgpuSettings::default();
    let backends = settings.backends.ok_or(DeviceError::NoAdapter)?;
    let created = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        bevy::tasks::block_on(initialize_renderer(backends, None, &settings))
    }));
    created.map(RenderCreation::from).map_err(|_| DeviceError::NoAdapter)
}

/// A headless app with Bevy's renderer on the machine's GPU (or software Vulkan) and
/// the crate's shaders, no window (`DefaultPlugins` without logging or the Ctrl-C
/// handler); `extra` adds the plugins of the work to run before the app is finished.
/// For rendering into an `Image` from tests and tools; a machine without an adapter
/// gets [`DeviceError::NoAdapter`], not Bevy's start-up panic.
pub fn headless_render_app(extra: impl FnOnce(&mut App)) -> Result<App, DeviceError> {
    let creation = render_creation()?;
    let mut app = App::new();
    app.add_plugins((
        bevy::app::PluginGroup::build(bevy::DefaultPlugins)
            .disable::<bevy::log::LogPlugin>()
            .disable::<bevy::app::TerminalCtrlCHandlerPlugin>()
            .set(bevy::window::WindowPlugin {
                primary_window: None,
                exit_condition: bevy::window::ExitCondition::DontExit,
                close_when_requested: false,
                ..Default::default()
            })
            .set(RenderPlugin {
                render_creation: creation,
                synchronous_pipeline_compilation: true,
                ..Default::default()
            }),
        FractureShadersPlugin,
    ));
    extra(&mut app);
    while app.plugins_state() == PluginsState::Adding {
        bevy::tasks::tick_global_task_pools_on_main_thread();
    }
    app.finish();
    app.cleanup();
    Ok(app)
}

/// Evaluates every WGSL BSSRDF function (`shaders/bssrdf.wgsl`) at each sample on the
/// render device, in f32, and reads the results back: for checking the port against
/// the Rust functions ([`BssrdfValues::reference`]) on the user's own adapter.
pub fn evaluate_bssrdf_on_device(samples: &[BssrdfSample]) -> Result<Vec<BssrdfValues>, DeviceError> {
    if samples.is_empty() {
        return Ok(Vec::new());
    }
    let inputs: Vec<f32> = samples
        .iter()
        .flat_map(|s| {
            [
                s.sigma_s_prime,
                s.sigma_a,
                s.eta,
                s.r,
                s.cos_i,
                s.cos_o,
                s.cos_phase,
                s.g,
            ]
        })
        .collect();
    let job = ComputeJob {
        shader: BSSRDF_PROBE_SHADER,
        buffers: vec![
            (inputs.iter().flat_map(|x| x.to_le_bytes()).collect(), false),
            (vec![0u8; 64 * samples.len()], true),
        ],
        passes: vec![("probe", [(samples.len() as u32).div_ceil(64), 1, 1])],
        readback: 1,
        // The shader sets each sample's last value to 1.
        done: |f| f.chunks_exact(16).all(|v| v[15] == 1.0),
    };
    let (floats, _) = run_compute(job)?;
    Ok((0..samples.len())
        .map(|i| BssrdfValues::from_device(&floats[16 * i..16 * i + 16]))
        .collect())
}

/// Renders `scene` through `camera` on the render device with `shaders/trace.wgsl`:
/// the same packed data, sampling and math as [`super::render_cpu`], in f32. Returns
/// the image and the seconds from encoding the dispatch to the image's arrival on the
/// CPU (on a software device, a regression figure only).
pub fn render_on_device(
    scene: &RenderScene,
    camera: &Camera,
    settings: &TraceSettings,
) -> Result<(RenderedImage, f64), DeviceError> {
    let packed = scene.packed();
    let params = packed_params(scene, camera, settings, &packed);
    let (buffers, groups) = trace_buffers(&packed, &params, camera.width, camera.height);
    let job = ComputeJob {
        shader: TRACE_SHADER,
        buffers: buffers.into_iter().enumerate().map(|(i, b)| (b, i >= 6)).collect(),
        passes: TRACE_ENTRY_POINTS.into_iter().zip(groups).collect(),
        readback: 7,
        // The shader writes 1 into every pixel's alpha.
        done: |f| f.chunks_exact(4).all(|p| p[3] == 1.0),
    };
    let (floats, seconds) = run_compute(job)?;
    let pixels = (camera.width * camera.height) as usize;
    let image = RenderedImage {
        width: camera.width,
        height: camera.height,
        pixels: floats
            .chunks_exact(4)
            .take(pixels)
            .map(|p| [p[0], p[1], p[2], p[3]])
            .collect(),
    };
    Ok((image, seconds))
}

/// The entry points of `shaders/trace.wgsl`, dispatched in this order.
pub(crate) const TRACE_ENTRY_POINTS: [&str; 3] = ["irradiance_samples", "clusters", "render"];

/// The tracer's eight storage buffers, as bytes in binding order (the last two, the
/// irradiance and the image, written by the shader), and the workgroups of each entry
/// point. Samples and their trees share a buffer, as do their irradiance and the
/// trees' clusters: eight storage buffers is the portable limit per stage. Every
/// buffer holds at least one vector (a binding cannot be empty).
pub(crate) fn trace_buffers(
    packed: &PackedScene,
    params: &[[u32; 4]],
    width: u32,
    height: u32,
) -> ([Vec<u8>; 8], [[u32; 3]; 3]) {
    let words = |v: &[[u32; 4]]| -> Vec<u8> {
        let mut out: Vec<u8> = v.iter().flatten().flat_map(|w| w.to_le_bytes()).collect();
        out.resize(out.len().max(16), 0);
        out
    };
    let samples = (packed.samples.len() / 2) as u32;
    let nodes = (packed.sss_nodes.len() / 2) as u32;
    let mut geometry = words(&packed.samples);
    geometry.extend(words(&packed.sss_nodes));
    let buffers = [
        words(params),
        words(&packed.nodes),
        words(&packed.triangles),
        words(&packed.materials),
        words(&packed.bodies),
        geometry,
        vec![0u8; 16 * (samples + nodes).max(1) as usize],
        vec![0u8; 16 * (width * height).max(1) as usize],
    ];
    let groups = [
        [samples.div_ceil(64).max(1), 1, 1],
        [nodes.div_ceil(64).max(1), 1, 1],
        [width.div_ceil(8), height.div_ceil(8), 1],
    ];
    (buffers, groups)
}

/// Work for the device: storage buffers (bytes, and whether the shader writes them)
/// bound in order at group 0, compute entry points dispatched once in order, the
/// buffer read back, and how to tell its contents are the results (a readback mapped
/// before the dispatch carries the initial contents).
struct ComputeJob {
    shader: Handle<Shader>,
    buffers: Vec<(Vec<u8>, bool)>,
    passes: Vec<(&'static str, [u32; 3])>,
    readback: usize,
    done: fn(&[f32]) -> bool,
}

/// Runs `job` in a headless render app and returns the read-back buffer as f32 values
/// and the seconds from encoding the dispatch to the data's arrival on the CPU.
fn run_compute(job: ComputeJob) -> Result<(Vec<f32>, f64), DeviceError> {
    let result = JobResult::default();
    let shared = result.clone();
    let done = job.done;
    let mut app = headless_render_app(move |app| {
        app.insert_resource(JobInput(job))
            .insert_resource(shared)
            .add_plugins(ExtractResourcePlugin::<JobBuffers>::default())
            .add_systems(Startup, job_setup);
        if let Some(render_app) = app.get_sub_app_mut(RenderApp) {
            render_app
                .add_systems(
                    Render,
                    (
                        job_pipelines.in_set(RenderSystems::PrepareResources),
                        job_bind_group.in_set(RenderSystems::PrepareBindGroups),
                    ),
                )
                .add_systems(RenderGraph, job_dispatch);
        }
    })?;
    const FRAMES: usize = 600;
    for _ in 0..FRAMES {
        app.update();
        if let Some(render_app) = app.get_sub_app(RenderApp) {
            let world = render_app.world();
            let _ = world.resource::<RenderDevice>().poll(PollType::Poll);
            if let Some(p) = world.get_resource::<JobPipelines>() {
                for &id in &p.pipelines {
                    if let CachedPipelineState::Err(e) =
                        world.resource::<PipelineCache>().get_compute_pipeline_state(id)
                    {
                        return Err(DeviceError::Pipeline(e.to_string()));
                    }
                }
            }
        }
        let latest = result.0.lock().map(|d| d.clone()).unwrap_or_default();
        if let Some((data, seconds)) = latest {
            let floats: Vec<f32> = data
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            if done(&floats) {
                return Ok((floats, seconds));
            }
        }
    }
    Err(DeviceError::Timeout(FRAMES))
}

#[derive(Resource)]
struct JobInput(ComputeJob);

/// Read-back bytes and the seconds since the dispatch was encoded.
type Delivered = (Vec<u8>, f64);

/// The latest readback after the dispatch.
#[derive(Resource, Clone, Default)]
struct JobResult(Arc<Mutex<Option<Delivered>>>);

/// When the dispatch was encoded (shared by the two worlds).
#[derive(Clone, Default)]
struct Dispatched(Arc<Mutex<Option<std::time::Instant>>>);

#[derive(Resource, Clone, ExtractResource)]
struct JobBuffers {
    shader: Handle<Shader>,
    buffers: Vec<(Handle<ShaderBuffer>, bool)>,
    passes: Vec<(&'static str, [u32; 3])>,
    dispatched: Dispatched,
}

#[derive(Resource)]
struct JobPipelines {
    layout: BindGroupLayoutDescriptor,
    pipelines: Vec<CachedComputePipelineId>,
}

#[derive(Resource)]
struct JobBindGroup(BindGroup);

fn job_setup(
    mut commands: Commands,
    mut input: ResMut<JobInput>,
    result: Res<JobResult>,
    mut assets: ResMut<Assets<ShaderBuffer>>,
) {
    let job = &mut input.0;
    let dispatched = Dispatched::default();
    let mut buffers = Vec::new();
    for (k, (bytes, writable)) in job.buffers.iter_mut().enumerate() {
        // A binding needs at least one element.
        if bytes.len() < 16 {
            bytes.resize(16, 0);
        }
        let mut buffer = ShaderBuffer::new(bytes, RenderAssetUsages::RENDER_WORLD);
        if k == job.readback {
            buffer.buffer_description.usage |= BufferUsages::COPY_SRC;
        }
        let handle = assets.add(buffer);
        if k == job.readback {
            let (sink, since) = (result.0.clone(), dispatched.clone());
            commands
                .spawn(Readback::buffer(handle.clone()))
                .observe(move |event: On<ReadbackComplete>| {
                    // Readbacks before the dispatch carry the initial contents.
                    let Some(t) = since.0.lock().ok().and_then(|t| *t) else {
                        return;
                    };
                    if let Ok(mut slot) = sink.lock() {
                        *slot = Some((event.data.clone(), t.elapsed().as_secs_f64()));
                    }
                });
        }
        buffers.push((handle, *writable));
    }
    commands.insert_resource(JobBuffers {
        shader: job.shader.clone(),
        buffers,
        passes: job.passes.clone(),
        dispatched,
    });
}

/// Queues the job's pipelines once its buffers have reached the render world.
fn job_pipelines(
    mut commands: Commands,
    pipeline_cache: Res<PipelineCache>,
    job: Option<Res<JobBuffers>>,
    existing: Option<Res<JobPipelines>>,
) {
    let (Some(job), None) = (job, existing) else {
        return;
    };
    let entries: Vec<_> = job
        .buffers
        .iter()
        .map(|&(_, writable)| {
            if writable {
                storage_buffer_sized(false, None)
            } else {
                storage_buffer_read_only_sized(false, None)
            }
        })
        .enumerate()
        .map(|(i, entry)| entry.build(i as u32, ShaderStages::COMPUTE))
        .collect();
    let layout = BindGroupLayoutDescriptor::new("bevy_fracture_compute", &entries);
    let pipelines = job
        .passes
        .iter()
        .map(|&(entry, _)| {
            pipeline_cache.queue_compute_pipeline(ComputePipelineDescriptor {
                label: Some(format!("bevy_fracture_{entry}").into()),
                layout: vec![layout.clone()],
                shader: job.shader.clone(),
                entry_point: Some(entry.into()),
                ..Default::default()
            })
        })
        .collect();
    commands.insert_resource(JobPipelines { layout, pipelines });
}

fn job_bind_group(
    mut commands: Commands,
    pipelines: Option<Res<JobPipelines>>,
    job: Option<Res<JobBuffers>>,
    existing: Option<Res<JobBindGroup>>,
    gpu_buffers: Res<RenderAssets<GpuShaderBuffer>>,
    render_device: Res<RenderDevice>,
    pipeline_cache: Res<PipelineCache>,
) {
    let (Some(pipelines), Some(job), None) = (pipelines, job, existing) else {
        return;
    };
    let Some(gpu): Option<Vec<_>> = job.buffers.iter().map(|(h, _)| gpu_buffers.get(h)).collect() else {
        return;
    };
    let entries: Vec<BindGroupEntry> = gpu
        .iter()
        .enumerate()
        .map(|(i, b)| BindGroupEntry {
            binding: i as u32,
            resource: b.buffer.as_entire_binding(),
        })
        .collect();
    let bind_group = render_device.create_bind_group(
        "bevy_fracture_compute",
        &pipeline_cache.get_bind_group_layout(&pipelines.layout),
        &entries,
    );
    commands.insert_resource(JobBindGroup(bind_group));
}

fn job_dispatch(
    mut render_context: RenderContext,
    pipeline_cache: Res<PipelineCache>,
    pipelines: Option<Res<JobPipelines>>,
    bind_group: Option<Res<JobBindGroup>>,
    job: Option<Res<JobBuffers>>,
) {
    let (Some(pipelines), Some(bind_group), Some(job)) = (pipelines, bind_group, job) else {
        return;
    };
    let Ok(mut dispatched) = job.dispatched.0.lock() else {
        return;
    };
    if dispatched.is_some() {
        return;
    }
    let Some(compute): Option<Vec<_>> = pipelines
        .pipelines
        .iter()
        .map(|&id| pipeline_cache.get_compute_pipeline(id))
        .collect()
    else {
        return;
    };
    let mut pass = render_context
        .command_encoder()
        .begin_compute_pass(&ComputePassDescriptor {
            label: Some("bevy_fracture_compute"),
            ..Default::default()
        });
    pass.set_bind_group(0, &bind_group.0, &[]);
    for (pipeline, &(_, groups)) in compute.into_iter().zip(&job.passes) {
        pass.set_pipeline(pipeline);
        pass.dispatch_workgroups(groups[0], groups[1], groups[2]);
    }
    *dispatched = Some(std::time::Instant::now());
}
