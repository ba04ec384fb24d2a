// Helpers shared by several passes (pasted in by #include).

// Display encoding: gamma 2 (square and square root) stands in for sRGB's 2.2 curve. The
// difference is invisible here and pow() is costly on a software rasteriser.
vec3 srgb_to_linear(vec3 c) {
    return c * c;
}

vec3 linear_to_srgb(vec3 c) {
    return sqrt(clamp(c, 0.0, 1.0));
}

float luminance(vec3 c) {
    return dot(c, vec3(0.2126, 0.7152, 0.0722));
}

// Overlay colour for thickness / target: blue when thin, green on target (up to the
// tolerance above it), red when too thick. Piecewise linear, written as a sum of clamped ramps
// (the same colours as a chain of tests, which a software rasteriser would run every branch of).
vec3 thickness_colour(float ratio, float tolerance) {
    const vec3 thin = vec3(0.05, 0.25, 1.0);
    const vec3 half_way = vec3(0.0, 0.75, 0.9);
    const vec3 on_target = vec3(0.1, 0.9, 0.15);
    const vec3 thick = vec3(1.0, 0.08, 0.05);
    return thin + (half_way - thin) * clamp(ratio * 2.0, 0.0, 1.0)
           + (on_target - half_way) * clamp(ratio * 2.0 - 1.0, 0.0, 1.0)
           + (thick - on_target) * clamp((ratio - 1.0 - tolerance) * 4.0, 0.0, 1.0);
}

// View-space position from a pixel's linear depth: proj_info = (P00, P11, P02, P12) of the
// projection (asymmetric frusta of stereo eyes included).
vec3 view_position(vec2 uv, float depth, vec4 proj_info) {
    vec2 ndc = uv * 2.0 - 1.0;
    return vec3(depth * (ndc.x + proj_info.z) / proj_info.x,
                depth * (ndc.y + proj_info.w) / proj_info.y,
                -depth);
}

// The G-buffer is one RGBA8 target: the normal octahedron-encoded in rg (Cigolle et al. 2014,
// "A survey of efficient representations for independent unit vectors", JCGT 3(2); 8 + 8 bits
// keep it within about half a degree) and a 16-bit coat code in ba: bit 15 = inside the
// assessed region, bits 0-14 = thickness in steps of COAT_MAX_M / 32766 (up to PART_CODE - 1);
// PART_CODE + k marks a part of paint k of the frame's palette (renderer.PART_PAINTS of them).
const float COAT_MAX_M = 1.0;
const float PART_PAINTS = 64.0;
const float PART_CODE = 32768.0 - PART_PAINTS;

// (octahedron_encode takes any length of n: it scales by the sum of the absolute components,
// with one reciprocal; n.z is only tested for its sign)
vec2 octahedron_encode(vec3 n) {
    vec2 p = n.xy * (1.0 / (abs(n.x) + abs(n.y) + abs(n.z)));
    vec2 fold = (1.0 - abs(p.yx)) * vec2(p.x >= 0.0 ? 1.0 : -1.0, p.y >= 0.0 ? 1.0 : -1.0);
    return (n.z < 0.0 ? fold : p) * 0.5 + 0.5;
}

vec3 octahedron_decode(vec2 e) {
    e = e * 2.0 - 1.0;
    vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    float t = max(-n.z, 0.0);
    n.xy += vec2(n.x >= 0.0 ? -t : t, n.y >= 0.0 ? -t : t);
    return normalize(n);
}

// coat code (a whole number 0..65535) <-> two unsigned-normalised bytes
vec2 code_encode(float code) {
    float high = floor(code / 256.0);
    return vec2(high, code - high * 256.0) / 255.0;
}

float code_decode(vec2 bytes) {
    vec2 b = floor(bytes * 255.0 + 0.5);
    return b.x * 256.0 + b.y;
}

// Linear (view) depth in metres of a depth-buffer value d (0..1); depth_info = (P22, P23) of
// the projection. The cleared depth (1.0) reads as the far plane: test d < 1.0 for geometry.
float linear_depth(float d, vec2 depth_info) {
    return depth_info.y / (d * 2.0 - 1.0 + depth_info.x);
}

// HDR -> display colour: exposure and the ACES filmic curve (Narkowicz 2015 fit), then the
// display encoding.
vec3 tone_map(vec3 hdr, float exposure) {
    vec3 x = hdr * exposure;
    return linear_to_srgb(clamp((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0));
}
