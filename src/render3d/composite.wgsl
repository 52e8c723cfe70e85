// Copies the renderer's own (sRGB-encoded) colour target into the current viewport, texel for texel.

@group(0) @binding(0) var source: texture_2d<f32>;

struct CopyOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

// One triangle covering the viewport: uv (0,0), (2,0), (0,2).
@vertex
fn vs_full(@builtin(vertex_index) i: u32) -> CopyOut {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    var out: CopyOut;
    out.clip = vec4<f32>(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0, 0.0, 1.0);
    out.uv = uv;
    return out;
}

fn fetch(uv: vec2<f32>) -> vec4<f32> {
    let dims = textureDimensions(source);
    let texel = min(vec2<u32>(max(uv, vec2<f32>(0.0)) * vec2<f32>(dims)), dims - vec2<u32>(1u));
    return textureLoad(source, texel, 0);
}

// Non-sRGB targets (egui's usual case): a plain copy of the encoded values.
@fragment
fn fs_copy(f: CopyOut) -> @location(0) vec4<f32> {
    return fetch(f.uv);
}

// sRGB targets encode on write, so decode here to keep the copy exact.
@fragment
fn fs_copy_decode(f: CopyOut) -> @location(0) vec4<f32> {
    let c = fetch(f.uv);
    let lo = c.rgb / 12.92;
    let hi = pow((c.rgb + vec3<f32>(0.055)) / 1.055, vec3<f32>(2.4));
    return vec4<f32>(select(hi, lo, c.rgb <= vec3<f32>(0.04045)), c.a);
}
