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
    BindGroup, BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries, BufferUsages,
    CachedComputePipelineId, CachedPipelineState, ComputePassDescriptor, ComputePipelineDescriptor, PipelineCache,
    PollType, ShaderStages,
};
use bevy::render::renderer::{RenderContext, RenderDevice, RenderGraph, initialize_renderer};
use bevy::render::settings::{RenderCreation, WgpuSettings};
use bevy::render::storage::{GpuShaderBuffer, ShaderBuffer};
use bevy::render::{Render, RenderApp, RenderPlugin, RenderStartup, RenderSystems};
use bevy::shader::Shader;

use super::bssrdf::{
    Dipole, diffuse_fresnel_reflectance, fresnel_reflectance, henyey_greenstein, refracted_cosine, single_scattering,
};

/// `shaders/bssrdf.wgsl`, import path `bevy_fracture::bssrdf`: the BSSRDF of paper
/// §2.1, a function-for-function port of [`super::bssrdf`].
pub const BSSRDF_SHADER: Handle<Shader> = uuid_handle!("5b0c3f4e-3c53-4a1e-9a55-7f3e0d2b6a01");
/// `shaders/bssrdf_probe.wgsl`: evaluates every BSSRDF function over a list of inputs.
pub const BSSRDF_PROBE_SHADER: Handle<Shader> = uuid_handle!("5b0c3f4e-3c53-4a1e-9a55-7f3e0d2b6a02");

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
}

impl BssrdfValues {
    /// The names of the fields, in the order of [`BssrdfValues::to_array`].
    pub const NAMES: [&'static str; 14] = [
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
        }
    }

    /// The values in the order of [`BssrdfValues::NAMES`].
    pub fn to_array(&self) -> [f64; 14] {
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
/// the crate's shaders, no window; `extra` adds the plugins of the work to run.
fn headless_render_app(extra: impl FnOnce(&mut App)) -> Result<App, DeviceError> {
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
    let result = ProbeResult::default();
    let shared = result.clone();
    let mut app = headless_render_app(move |app| {
        app.insert_resource(ProbeInput(inputs))
            .insert_resource(shared)
            .add_plugins(ExtractResourcePlugin::<ProbeBuffers>::default())
            .add_systems(Startup, probe_setup);
        if let Some(render_app) = app.get_sub_app_mut(RenderApp) {
            render_app
                .add_systems(RenderStartup, probe_pipeline)
                .add_systems(Render, probe_bind_group.in_set(RenderSystems::PrepareBindGroups))
                .add_systems(RenderGraph, probe_dispatch);
        }
    })?;
    const FRAMES: usize = 600;
    for _ in 0..FRAMES {
        app.update();
        if let Some(render_app) = app.get_sub_app(RenderApp) {
            let _ = render_app.world().resource::<RenderDevice>().poll(PollType::Poll);
            let world = render_app.world();
            if let Some(p) = world.get_resource::<ProbePipeline>()
                && let CachedPipelineState::Err(e) =
                    world.resource::<PipelineCache>().get_compute_pipeline_state(p.pipeline)
            {
                return Err(DeviceError::Pipeline(e.to_string()));
            }
        }
        let data = result.0.lock().map(|d| d.clone()).unwrap_or_default();
        if let Some(data) = data {
            let floats: Vec<f32> = data
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            // The shader sets each sample's last value to 1; earlier readbacks may
            // precede the dispatch.
            if floats.len() >= 16 * samples.len() && (0..samples.len()).all(|i| floats[16 * i + 15] == 1.0) {
                return Ok((0..samples.len())
                    .map(|i| BssrdfValues::from_device(&floats[16 * i..16 * i + 16]))
                    .collect());
            }
        }
    }
    Err(DeviceError::Timeout(FRAMES))
}

#[derive(Resource)]
struct ProbeInput(Vec<f32>);

#[derive(Resource, Clone, Default)]
struct ProbeResult(Arc<Mutex<Option<Vec<u8>>>>);

#[derive(Resource, Clone, ExtractResource)]
struct ProbeBuffers {
    input: Handle<ShaderBuffer>,
    output: Handle<ShaderBuffer>,
    samples: u32,
}

#[derive(Resource)]
struct ProbePipeline {
    layout: BindGroupLayoutDescriptor,
    pipeline: CachedComputePipelineId,
}

#[derive(Resource)]
struct ProbeBindGroup(BindGroup);

fn probe_setup(
    mut commands: Commands,
    input: Res<ProbeInput>,
    result: Res<ProbeResult>,
    mut buffers: ResMut<Assets<ShaderBuffer>>,
) {
    let bytes: Vec<u8> = input.0.iter().flat_map(|x| x.to_le_bytes()).collect();
    let samples = (input.0.len() / 8) as u32;
    let input = buffers.add(ShaderBuffer::new(&bytes, RenderAssetUsages::RENDER_WORLD));
    let mut output = ShaderBuffer::new(&vec![0u8; 64 * samples as usize], RenderAssetUsages::RENDER_WORLD);
    output.buffer_description.usage |= BufferUsages::COPY_SRC;
    let output = buffers.add(output);
    let sink = result.0.clone();
    commands
        .spawn(Readback::buffer(output.clone()))
        .observe(move |event: On<ReadbackComplete>| {
            if let Ok(mut slot) = sink.lock() {
                *slot = Some(event.data.clone());
            }
        });
    commands.insert_resource(ProbeBuffers { input, output, samples });
}

fn probe_pipeline(mut commands: Commands, pipeline_cache: Res<PipelineCache>) {
    let layout = BindGroupLayoutDescriptor::new(
        "bevy_fracture_bssrdf_probe",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE,
            (
                storage_buffer_read_only_sized(false, None),
                storage_buffer_sized(false, None),
            ),
        ),
    );
    let pipeline = pipeline_cache.queue_compute_pipeline(ComputePipelineDescriptor {
        label: Some("bevy_fracture_bssrdf_probe".into()),
        layout: vec![layout.clone()],
        shader: BSSRDF_PROBE_SHADER,
        entry_point: Some("probe".into()),
        ..Default::default()
    });
    commands.insert_resource(ProbePipeline { layout, pipeline });
}

fn probe_bind_group(
    mut commands: Commands,
    pipeline: Option<Res<ProbePipeline>>,
    buffers: Option<Res<ProbeBuffers>>,
    existing: Option<Res<ProbeBindGroup>>,
    gpu_buffers: Res<RenderAssets<GpuShaderBuffer>>,
    render_device: Res<RenderDevice>,
    pipeline_cache: Res<PipelineCache>,
) {
    let (Some(pipeline), Some(buffers), None) = (pipeline, buffers, existing) else {
        return;
    };
    let (Some(input), Some(output)) = (gpu_buffers.get(&buffers.input), gpu_buffers.get(&buffers.output)) else {
        return;
    };
    let bind_group = render_device.create_bind_group(
        "bevy_fracture_bssrdf_probe",
        &pipeline_cache.get_bind_group_layout(&pipeline.layout),
        &BindGroupEntries::sequential((
            input.buffer.as_entire_buffer_binding(),
            output.buffer.as_entire_buffer_binding(),
        )),
    );
    commands.insert_resource(ProbeBindGroup(bind_group));
}

fn probe_dispatch(
    mut render_context: RenderContext,
    pipeline_cache: Res<PipelineCache>,
    pipeline: Option<Res<ProbePipeline>>,
    bind_group: Option<Res<ProbeBindGroup>>,
    buffers: Option<Res<ProbeBuffers>>,
) {
    let (Some(pipeline), Some(bind_group), Some(buffers)) = (pipeline, bind_group, buffers) else {
        return;
    };
    let Some(compute) = pipeline_cache.get_compute_pipeline(pipeline.pipeline) else {
        return;
    };
    let mut pass = render_context
        .command_encoder()
        .begin_compute_pass(&ComputePassDescriptor {
            label: Some("bevy_fracture_bssrdf_probe"),
            ..Default::default()
        });
    pass.set_pipeline(compute);
    pass.set_bind_group(0, &bind_group.0, &[]);
    pass.dispatch_workgroups(buffers.samples.div_ceil(64), 1, 1);
}
