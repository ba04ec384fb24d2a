// Depth-aware blur of the reduced-size occlusion targets over 4x4 texels with four bilinear
// taps (each averages a 2x2 block), which removes the SSAO kernel-rotation noise; taps from a
// much nearer or farther surface are dropped so neither occlusion nor shadow smears across
// depth edges. Slots 2 and 3 are read only while in use. Done here, at reduced size, so the
// shading pass needs one tap.
uniform sampler2D occlusion_tex;  // ambient occlusion, linear depth, shadow slots 0, 1
uniform sampler2D more_shadow;    // shadow slots 2, 3
uniform int shadow_count;

in vec2 v_uv;
layout(location = 0) out vec4 out_occlusion;
layout(location = 1) out vec2 out_more_shadow;

void main() {
    vec2 texel = 1.0 / vec2(textureSize(occlusion_tex, 0));
    vec4 centre = texture(occlusion_tex, v_uv);
    float z = centre.g;
    vec4 sum = vec4(0.0);
    vec2 more = vec2(0.0);
    float weight = 1e-4;
    for (int i = 0; i < 4; ++i) {
        vec2 uv = v_uv + (vec2(i & 1, i >> 1) * 2.0 - 1.0) * texel;
        vec4 s = texture(occlusion_tex, uv);
        float w = abs(s.g - z) < 0.1 * z ? 1.0 : 0.0;
        sum += s * w;
        if (shadow_count > 2) more += texture(more_shadow, uv).rg * w;
        weight += w;
    }
    if (weight < 0.5) {
        out_occlusion = centre;
        out_more_shadow = shadow_count > 2 ? texture(more_shadow, v_uv).rg : vec2(1.0);
        return;
    }
    out_occlusion = vec4(sum.r / weight, z, sum.ba / weight);  // keep this texel's own depth
    out_more_shadow = more / weight;
}
