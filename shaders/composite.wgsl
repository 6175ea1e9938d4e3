// Composites the ray-traced fracture bodies over Bevy's rasterised scene: a pixel the
// tracer saw a body through (alpha = 1 + NDC depth) replaces the scene's colour where
// that body is nearer than what was rasterised there (reverse Z: larger is nearer).
#import bevy_core_pipeline::fullscreen_vertex_shader::FullscreenVertexOutput

@group(0) @binding(0) var<storage, read> image: array<vec4<f32>>;
@group(0) @binding(1) var scene_depth: texture_depth_2d;
@group(0) @binding(2) var<storage, read> size: vec4<u32>;

@fragment
fn composite(in: FullscreenVertexOutput) -> @location(0) vec4<f32> {
    let p = vec2<u32>(in.position.xy);
    if p.x >= size.x || p.y >= size.y {
        discard;
    }
    let px = image[p.y * size.x + p.x];
    if px.w <= 1.0 {
        discard;
    }
    let traced = px.w - 1.0;
    let rasterised = textureLoad(scene_depth, vec2<i32>(p), 0);
    // Ties go to the tracer: the body's own rasterised mesh lies at the same depth.
    if traced < rasterised - 1e-5 {
        discard;
    }
    return vec4(px.rgb, 1.0);
}
