// dirl-render: one uniform block per view (bound at a dynamic offset), two pipelines.
//  - background (drawn after the mesh): one full-viewport triangle per view; sky gradient above the horizon,
//    hazy ground below it, computed from each pixel's view ray.
//  - mesh: the track mesh, flat-shaded colours baked into the vertices, distance fog; with
//    visual randomisation (vs_mesh_vr, its own pipeline), each vertex's colour is relit for the
//    view's light (from its face normal) and multiplied by the view's tint of its surface class.

struct View {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    // Camera axes in world space; right and up are scaled by tan(fov / 2).
    fwd: vec4<f32>,
    right: vec4<f32>,
    up: vec4<f32>,
    sky_top: vec4<f32>,
    sky_horizon: vec4<f32>,
    ground: vec4<f32>,
    // Fog start (m), end (m), strength at the end, nominal eye height for the ground (m).
    fog: vec4<f32>,
    // Visual randomisation (vs_mesh_vr): RGBA8 colour multipliers (x2) of the surface classes
    // 0..6 in order.
    tint: array<vec4<u32>, 2>,
    // The view's light (direction xyz, ambient w) and the one baked into the vertex colours.
    light: vec4<f32>,
    base_light: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;

fn fog_amount(d: f32) -> f32 {
    return clamp((d - view.fog.x) / (view.fog.y - view.fog.x), 0.0, 1.0) * view.fog.z;
}

struct MeshOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec3<f32>,
};

@vertex
fn vs_mesh(@location(0) pos: vec3<f32>, @location(1) color: vec4<f32>) -> MeshOut {
    var o: MeshOut;
    o.clip = view.view_proj * vec4<f32>(pos, 1.0);
    // Fog by depth along the view axis (clip w): no square root a vertex.
    let f = fog_amount(o.clip.w);
    o.color = mix(color.rgb, view.sky_horizon.rgb, f);
    return o;
}

fn unpack_tint(w: u32) -> vec3<f32> {
    return unpack4x8unorm(w).rgb * 2.0;
}

// The mesh under visual randomisation (a pipeline of its own, so that the plain one stays as
// cheap as before): the baked colour is albedo x k(base light); scale it to k(view light) and
// multiply it by the view's tint of the vertex's surface class. The normals are unit to
// within their 8-bit rounding. Selects rather than an index into the tints: llvmpipe runs
// vertices 8 at a time, where a per-vertex index into a uniform array is a slow gather.
@vertex
fn vs_mesh_vr(@location(0) pos: vec3<f32>, @location(1) color: vec4<f32>, @location(2) normal: vec4<f32>) -> MeshOut {
    var o: MeshOut;
    o.clip = view.view_proj * vec4<f32>(pos, 1.0);
    let f = fog_amount(o.clip.w);
    let n = normal.xyz;
    let k0 = view.base_light.w + (1.0 - view.base_light.w) * max(dot(n, view.base_light.xyz), 0.0);
    let k1 = view.light.w + (1.0 - view.light.w) * max(dot(n, view.light.xyz), 0.0);
    let cls = normal.w * 127.0;
    let a = view.tint[0];
    let b = view.tint[1];
    var t = unpack_tint(a.x);
    t = select(t, unpack_tint(a.y), cls > 0.5);
    t = select(t, unpack_tint(a.z), cls > 1.5);
    t = select(t, unpack_tint(a.w), cls > 2.5);
    t = select(t, unpack_tint(b.x), cls > 3.5);
    t = select(t, unpack_tint(b.y), cls > 4.5);
    t = select(t, unpack_tint(b.z), cls > 5.5);
    let c = clamp(color.rgb * (k1 / max(k0, 0.05)) * t, vec3<f32>(0.0), vec3<f32>(1.0));
    o.color = mix(c, view.sky_horizon.rgb, f);
    return o;
}

@fragment
fn fs_mesh(i: MeshOut) -> @location(0) vec4<f32> {
    return vec4<f32>(i.color, 1.0);
}

struct BgOut {
    @builtin(position) clip: vec4<f32>,
    // x: how far up the sky gradient, y: how much haze on the ground (both before clamping).
    // The z of the (unnormalised) view ray is linear across the screen, and so are these:
    // the fragment shader only clamps and mixes.
    @location(0) t: vec2<f32>,
    @location(1) up: f32,
};

@vertex
fn vs_background(@builtin(vertex_index) vi: u32) -> BgOut {
    // (-1, -1), (3, -1), (-1, 3): one triangle covering the viewport.
    let xy = vec2<f32>(f32((vi << 1u) & 2u) * 2.0 - 1.0, f32(vi & 2u) * 2.0 - 1.0);
    var o: BgOut;
    // At the far plane: drawn last, it fills only what the mesh left uncovered.
    o.clip = vec4<f32>(xy, 0.99999, 1.0);
    let e = (view.fwd.xyz + xy.x * view.right.xyz + xy.y * view.up.xyz).z;
    // Ground seen at a depression e from eye height h is h / -e away: the fog's start and end
    // distances are these depressions.
    let e_start = -view.fog.w / view.fog.x;
    let e_end = -view.fog.w / view.fog.y;
    o.t = vec2<f32>(e / 0.55, (e - e_start) / (e_end - e_start));
    o.up = e;
    return o;
}

@fragment
fn fs_background(i: BgOut) -> @location(0) vec4<f32> {
    let sky = mix(view.sky_horizon.rgb, view.sky_top.rgb, clamp(i.t.x, 0.0, 1.0));
    let ground = mix(view.ground.rgb, view.sky_horizon.rgb, clamp(i.t.y, 0.0, 1.0) * view.fog.z);
    return vec4<f32>(select(ground, sky, i.up >= 0.0), 1.0);
}
