// The hand: instanced unit meshes, Lambert + hemisphere ambient lighting in linear space, written
// sRGB-encoded into an Rgba8Unorm target. The ground grid is drawn by the same module.

struct Globals {
    view_proj: mat4x4<f32>,
    // xyz: unit direction towards the light (world).
    light_dir: vec4<f32>,
    // xyz: eye position (world).
    eye: vec4<f32>,
    // xyz: grid centre (world), w: half size (m).
    grid: vec4<f32>,
    // rgb: background, linear.
    background: vec4<f32>,
    // rgb: grid lines, linear; w: line spacing (m).
    grid_colour: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;

struct MeshIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    @location(6) n0: vec4<f32>,
    @location(7) n1: vec4<f32>,
    @location(8) n2: vec4<f32>,
    @location(9) colour: vec4<f32>,
};

struct MeshOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) colour: vec3<f32>,
    @location(2) world: vec3<f32>,
};

fn srgb_encode(c: vec3<f32>) -> vec3<f32> {
    let x = clamp(c, vec3<f32>(0.0), vec3<f32>(1.0));
    let lo = x * 12.92;
    let hi = 1.055 * pow(x, vec3<f32>(1.0 / 2.4)) - vec3<f32>(0.055);
    return select(hi, lo, x <= vec3<f32>(0.0031308));
}

@vertex
fn vs_mesh(v: MeshIn) -> MeshOut {
    let model = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let normal_matrix = mat3x3<f32>(v.n0.xyz, v.n1.xyz, v.n2.xyz);
    let world = model * vec4<f32>(v.position, 1.0);
    var out: MeshOut;
    out.clip = g.view_proj * world;
    out.normal = normal_matrix * v.normal;
    out.colour = v.colour.rgb;
    out.world = world.xyz;
    return out;
}

@fragment
fn fs_mesh(f: MeshOut) -> @location(0) vec4<f32> {
    var n = normalize(f.normal);
    let to_eye = normalize(g.eye.xyz - f.world);
    // Two-sided: an open cylinder end seen from inside is lit like its outside.
    if dot(n, to_eye) < 0.0 {
        n = -n;
    }
    let l = normalize(g.light_dir.xyz);
    let diffuse = max(dot(n, l), 0.0);
    let ambient = mix(0.16, 0.34, 0.5 + 0.5 * n.z);
    let h = normalize(l + to_eye);
    let specular = 0.12 * pow(max(dot(n, h), 0.0), 32.0);
    let lit = f.colour * (ambient + 0.78 * diffuse) + vec3<f32>(specular);
    return vec4<f32>(srgb_encode(lit), 1.0);
}

struct GridOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
};

@vertex
fn vs_grid(@builtin(vertex_index) i: u32) -> GridOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0),
    );
    let c = corners[i];
    let world = vec3<f32>(g.grid.xy + c * g.grid.w, g.grid.z);
    var out: GridOut;
    out.clip = g.view_proj * vec4<f32>(world, 1.0);
    out.world = world;
    return out;
}

@fragment
fn fs_grid(f: GridOut) -> @location(0) vec4<f32> {
    let cell = (f.world.xy - g.grid.xy) / g.grid_colour.w;
    let width = max(fwidth(cell), vec2<f32>(1e-6));
    let dist = abs(fract(cell - 0.5) - 0.5) / width;
    let line = 1.0 - min(min(dist.x, dist.y), 1.0);
    let r = length(f.world.xy - g.grid.xy) / g.grid.w;
    let fade = 1.0 - smoothstep(0.45, 1.0, r);
    let c = mix(g.background.rgb, g.grid_colour.rgb, line * fade);
    return vec4<f32>(srgb_encode(c), 1.0);
}
