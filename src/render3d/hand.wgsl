// The hand: a skinned mesh (dual-quaternion skinning), instanced boxes for the sensors, and the ground
// with a soft contact shadow. Lighting (a warm key light, a cool fill, a rim and a sky/ground
// ambient) is done in linear space and written sRGB-encoded into an Rgba8Unorm target.

struct Globals {
    view_proj: mat4x4<f32>,
    // xyz: eye position (world).
    eye: vec4<f32>,
    // xyz: unit direction towards the key light; towards the fill light (world).
    key_dir: vec4<f32>,
    fill_dir: vec4<f32>,
    // xyz: ground centre (world), w: half size (m).
    ground: vec4<f32>,
    // rgb: background, linear.
    background: vec4<f32>,
    // rgb: grid lines, linear; w: line spacing (m).
    grid_colour: vec4<f32>,
    // rgb: ground plane, linear; w: number of occluders.
    plane: vec4<f32>,
    // xyz: centre, w: radius (m), of the spheres that shadow the ground.
    occluders: array<vec4<f32>, 24>,
};

@group(0) @binding(0) var<uniform> g: Globals;

struct Bones {
    // Rotation (real part) and translation (dual part) of each bone's motion from the bind pose,
    // as quaternions (x, y, z, w).
    real: array<vec4<f32>, 17>,
    dual: array<vec4<f32>, 17>,
    // rgb: linear colour, a: opacity.
    colour: array<vec4<f32>, 17>,
};

@group(1) @binding(0) var<uniform> bones: Bones;

fn srgb_encode(c: vec3<f32>) -> vec3<f32> {
    let x = clamp(c, vec3<f32>(0.0), vec3<f32>(1.0));
    let lo = x * 12.92;
    let hi = 1.055 * pow(x, vec3<f32>(1.0 / 2.4)) - vec3<f32>(0.055);
    return select(hi, lo, x <= vec3<f32>(0.0031308));
}

fn qmul(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(a.w * b.xyz + b.w * a.xyz + cross(a.xyz, b.xyz), a.w * b.w - dot(a.xyz, b.xyz));
}

fn qrotate(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    return v + 2.0 * cross(q.xyz, cross(q.xyz, v) + q.w * v);
}

// Shading of a surface point: albedo lit by key, fill, rim and ambient.
fn shade(albedo: vec3<f32>, normal: vec3<f32>, world: vec3<f32>) -> vec3<f32> {
    var n = normalize(normal);
    let v = normalize(g.eye.xyz - world);
    if dot(n, v) < 0.0 {
        n = -n;
    }
    let key = normalize(g.key_dir.xyz);
    let fill = normalize(g.fill_dir.xyz);
    // Wrapped diffuse: light reaches a little past the terminator, as through skin.
    let wrap = 0.3;
    let d_key = max((dot(n, key) + wrap) / (1.0 + wrap), 0.0);
    let d_fill = max(dot(n, fill), 0.0);
    let ambient = mix(0.10, 0.24, 0.5 + 0.5 * n.z);
    let rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * 0.22;
    let h = normalize(key + v);
    let specular = 0.07 * pow(max(dot(n, h), 0.0), 24.0);
    let warm = vec3<f32>(1.0, 0.96, 0.9);
    let cool = vec3<f32>(0.75, 0.85, 1.0);
    return albedo * (ambient + 0.82 * d_key * warm + 0.3 * d_fill * cool + rim * cool)
        + vec3<f32>(specular);
}

struct SkinIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) bone: vec4<u32>,
    @location(3) weight: vec4<f32>,
};

struct SurfaceOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) colour: vec4<f32>,
    @location(2) world: vec3<f32>,
};

@vertex
fn vs_skin(v: SkinIn) -> SurfaceOut {
    let r0 = bones.real[v.bone.x];
    var real = vec4<f32>(0.0);
    var dual = vec4<f32>(0.0);
    var colour = vec4<f32>(0.0);
    for (var k = 0u; k < 4u; k = k + 1u) {
        let b = v.bone[k];
        let w = v.weight[k];
        let rk = bones.real[b];
        // Antipodal quaternions are one rotation: blend along the shorter arc.
        let s = select(1.0, -1.0, dot(r0, rk) < 0.0);
        real = real + rk * (w * s);
        dual = dual + bones.dual[b] * (w * s);
        colour = colour + bones.colour[b] * w;
    }
    let len = max(length(real), 1e-8);
    real = real / len;
    dual = dual / len;
    let t = 2.0 * qmul(dual, vec4<f32>(-real.xyz, real.w));
    let world = qrotate(real, v.position) + t.xyz;
    var out: SurfaceOut;
    out.clip = g.view_proj * vec4<f32>(world, 1.0);
    out.normal = qrotate(real, v.normal);
    out.colour = colour;
    out.world = world;
    return out;
}

@fragment
fn fs_skin(f: SurfaceOut) -> @location(0) vec4<f32> {
    return vec4<f32>(srgb_encode(shade(f.colour.rgb, f.normal, f.world)), 1.0);
}

// The ghost: the same skin, lit flatter and blended over what is drawn (the target holds encoded
// colours, so the blend happens on them, as egui blends).
@fragment
fn fs_ghost(f: SurfaceOut) -> @location(0) vec4<f32> {
    let n = normalize(f.normal);
    let v = normalize(g.eye.xyz - f.world);
    let edge = 1.0 - abs(dot(n, v));
    let lit = f.colour.rgb * (0.55 + 0.45 * max(dot(n, normalize(g.key_dir.xyz)), 0.0));
    let alpha = clamp(f.colour.a * (0.6 + 0.9 * edge), 0.0, 0.85);
    return vec4<f32>(srgb_encode(lit), alpha);
}

struct BoxIn {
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

@vertex
fn vs_mesh(v: BoxIn) -> SurfaceOut {
    let model = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let normal_matrix = mat3x3<f32>(v.n0.xyz, v.n1.xyz, v.n2.xyz);
    let world = model * vec4<f32>(v.position, 1.0);
    var out: SurfaceOut;
    out.clip = g.view_proj * world;
    out.normal = normal_matrix * v.normal;
    out.colour = v.colour;
    out.world = world.xyz;
    return out;
}

@fragment
fn fs_mesh(f: SurfaceOut) -> @location(0) vec4<f32> {
    return vec4<f32>(srgb_encode(shade(f.colour.rgb, f.normal, f.world)), 1.0);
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
    let world = vec3<f32>(g.ground.xy + c * g.ground.w, g.ground.z);
    var out: GridOut;
    out.clip = g.view_proj * vec4<f32>(world, 1.0);
    out.world = world;
    return out;
}

@fragment
fn fs_grid(f: GridOut) -> @location(0) vec4<f32> {
    let cell = (f.world.xy - g.ground.xy) / g.grid_colour.w;
    let width = max(fwidth(cell), vec2<f32>(1e-6));
    let dist = abs(fract(cell - 0.5) - 0.5) / width;
    let line = 1.0 - min(min(dist.x, dist.y), 1.0);
    // Soft contact shadow: each occluder darkens the ground below it, less and wider the higher it is.
    var occ = 0.0;
    let count = u32(g.plane.w);
    for (var k = 0u; k < count; k = k + 1u) {
        let o = g.occluders[k];
        let h = max(o.z - g.ground.z, 0.0);
        let spread = o.w + 0.7 * h;
        let d2 = dot(f.world.xy - o.xy, f.world.xy - o.xy);
        let strength = o.w / (o.w + 0.8 * h);
        occ = occ + 0.55 * strength * strength * exp(-d2 / (spread * spread));
    }
    let shadow = 1.0 - clamp(occ, 0.0, 0.7);
    let r = length(f.world.xy - g.ground.xy) / g.ground.w;
    let fade = 1.0 - smoothstep(0.35, 1.0, r);
    let plane = mix(g.plane.rgb, g.grid_colour.rgb, line * 0.6) * shadow;
    let c = mix(g.background.rgb, plane, fade);
    return vec4<f32>(srgb_encode(c), 1.0);
}
