// One directional light plus ambient (Lambert), a checker grid on planes,
// and distance fog that blends the ground into the sky colour at the horizon.

struct Globals {
    view_proj: mat4x4<f32>,
    // xyz: direction the light travels (unit), w: unused.
    light_dir: vec4<f32>,
    // xyz: camera position.
    eye: vec4<f32>,
    // ambient, diffuse, fog start, fog end (metres from the camera).
    shading: vec4<f32>,
    // rgb: sky (clear) colour.
    sky: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;

struct VertexIn {
    @location(0) pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
    @location(3) pattern: f32,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
    @location(3) pattern: f32,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = g.view_proj * vec4<f32>(v.pos, 1.0);
    out.world = v.pos;
    out.normal = v.normal;
    out.color = v.color;
    out.pattern = v.pattern;
    return out;
}

// 1 on the grid lines of a 1 m grid, 0 between them, filtered by the
// pixel's footprint so that far lines fade instead of flickering.
fn grid_line(xy: vec2<f32>, footprint: vec2<f32>) -> f32 {
    let w = max(footprint, vec2<f32>(1e-4));
    let d = abs(fract(xy - 0.5) - 0.5) / w;
    let line = 1.0 - clamp(min(d.x, d.y) - 0.5, 0.0, 1.0);
    // Where a pixel covers several cells the lines average out.
    let fade = clamp(1.5 - max(w.x, w.y) * 4.0, 0.0, 1.0);
    return line * fade;
}

@fragment
fn fs_main(f: VertexOut) -> @location(0) vec4<f32> {
    var base = f.color.rgb;
    // Derivatives only in uniform control flow, so before the branch.
    let w = fwidth(f.world.xy);
    if (f.pattern > 0.5) {
        let cell = floor(f.world.xy);
        let odd = abs(cell.x + cell.y) % 2.0;
        // The checker too averages out where cells get smaller than a pixel.
        let contrast = 0.12 * clamp(1.5 - max(w.x, w.y) * 2.0, 0.0, 1.0);
        base = base * (1.0 + contrast * (odd * 2.0 - 1.0));
        base = mix(base, base * 0.6, grid_line(f.world.xy, w) * 0.8);
    }
    var n = normalize(f.normal);
    let to_eye = g.eye.xyz - f.world;
    // Two-sided: a face seen from behind is lit as its front.
    if (dot(n, to_eye) < 0.0) {
        n = -n;
    }
    let lambert = max(dot(n, -g.light_dir.xyz), 0.0);
    var rgb = base * (g.shading.x + g.shading.y * lambert);
    let fog = smoothstep(g.shading.z, g.shading.w, length(to_eye));
    rgb = mix(rgb, g.sky.rgb, fog);
    return vec4<f32>(clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0)), f.color.a);
}
