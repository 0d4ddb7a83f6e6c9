// Lit tissue meshes: the opaque pass and the weighted blended OIT accumulation pass.

struct EyeUniform {
    clip_from_world: mat4x4<f32>,
    // xyz: eye position (mm), w: unused.
    eye_pos: vec4<f32>,
    // xyz: unit viewing direction, w: unused.
    forward: vec4<f32>,
    // xyz: unit direction toward the headlight (the camera), w: its strength.
    key_dir: vec4<f32>,
    // xyz: unit direction toward the fill light, w: its strength.
    fill_dir: vec4<f32>,
    // x: near depth (mm), y: far depth (mm), z: ambient, w: specular strength.
    params: vec4<f32>,
};

struct ObjectUniform {
    world_from_model: mat4x4<f32>,
    // Columns of the normal matrix (inverse transpose of the upper 3x3), w unused.
    normal_col0: vec4<f32>,
    normal_col1: vec4<f32>,
    normal_col2: vec4<f32>,
    // Linear RGB base colour and opacity.
    colour: vec4<f32>,
};

@group(0) @binding(0) var<uniform> eye: EyeUniform;
@group(1) @binding(0) var<uniform> object: ObjectUniform;

struct VsIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world_pos: vec3<f32>,
    @location(1) world_normal: vec3<f32>,
    // The mesh's opacity, handed to the fragment stage as a flat varying rather than read
    // there from the object uniform: fs_transparent writes it straight to an output, and Mesa's
    // lavapipe (22.x) then "inlines" that uniform, compiling a new fragment shader on every
    // draw that binds another object's uniform and never freeing it (the trainer's window
    // grew by about 2.5 MB a frame on lavapipe).
    @location(2) @interpolate(flat) opacity: f32,
};

@vertex
fn vs_main(v: VsIn) -> VsOut {
    let world = object.world_from_model * vec4<f32>(v.position, 1.0);
    let normal_matrix = mat3x3<f32>(object.normal_col0.xyz, object.normal_col1.xyz, object.normal_col2.xyz);
    var out: VsOut;
    out.clip = eye.clip_from_world * world;
    out.world_pos = world.xyz;
    out.world_normal = normal_matrix * v.normal;
    out.opacity = object.colour.a;
    return out;
}

// Blinn-Phong with a headlight and a fill light, two-sided (the normal is turned toward the viewer).
fn shade(world_pos: vec3<f32>, world_normal: vec3<f32>) -> vec3<f32> {
    let to_eye = normalize(eye.eye_pos.xyz - world_pos);
    var n = to_eye;
    let len = length(world_normal);
    if (len > 1e-20) {
        n = world_normal / len;
    }
    if (dot(n, to_eye) < 0.0) {
        n = -n;
    }
    let key = eye.key_dir.xyz;
    let fill = eye.fill_dir.xyz;
    let diffuse = eye.params.z
        + eye.key_dir.w * max(dot(n, key), 0.0)
        + eye.fill_dir.w * max(dot(n, fill), 0.0);
    let h_key = normalize(key + to_eye);
    let h_fill = normalize(fill + to_eye);
    let specular = eye.params.w * (pow(max(dot(n, h_key), 0.0), 48.0)
        + 0.4 * pow(max(dot(n, h_fill), 0.0), 48.0));
    return object.colour.rgb * diffuse + vec3<f32>(specular);
}

@fragment
fn fs_opaque(in: VsOut) -> @location(0) vec4<f32> {
    return vec4<f32>(shade(in.world_pos, in.world_normal), 1.0);
}

struct OitOut {
    // Premultiplied colour and alpha, times the weight; blended additively.
    @location(0) accum: vec4<f32>,
    // Alpha; blended as dst * (1 - src), giving the revealage prod(1 - alpha).
    @location(1) reveal: f32,
};

@fragment
fn fs_transparent(in: VsOut) -> OitOut {
    let alpha = in.opacity;
    let c = shade(in.world_pos, in.world_normal);
    // Depth normalised to the scene's near..far range; McGuire & Bavoil's eq. (9) with
    // that range mapped to 0..200 units: w = a * clamp(0.03 / (1e-5 + (z/200)^4), 1e-2, 3e3).
    let depth = dot(in.world_pos - eye.eye_pos.xyz, eye.forward.xyz);
    let d = clamp((depth - eye.params.x) / max(eye.params.y - eye.params.x, 1e-6), 0.0, 1.0);
    let weight = alpha * clamp(0.03 / (1e-5 + pow(d, 4.0)), 1e-2, 3e3);
    var out: OitOut;
    out.accum = vec4<f32>(c * alpha, alpha) * weight;
    out.reveal = alpha;
    return out;
}
