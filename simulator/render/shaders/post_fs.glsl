// HDR -> display in one pass: exposure and the ACES filmic curve (Narkowicz 2015 fit) to sRGB,
// then edge-detect anti-aliasing (FXAA-style: luma contrast of the neighbours finds edges, the
// pixel is blended along the edge). Tone mapping is done per tap, so no LDR copy is stored.
#include "common.glsl"

uniform sampler2D hdr;
uniform float exposure;

in vec2 v_uv;
out vec4 out_colour;

const float REDUCE_MIN = 1.0 / 128.0;
const float REDUCE_MUL = 1.0 / 8.0;
const float SPAN_MAX = 8.0;

vec3 aces(vec3 x) {
    return clamp((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0);
}

vec3 display(vec2 uv) {
    return linear_to_srgb(aces(texture(hdr, uv).rgb * exposure));
}

// display luma of a colour: the curve applied to its luminance (close enough to find edges)
float luma_of(vec3 c) {
    float y = luminance(c) * exposure;
    return sqrt(clamp((y * (2.51 * y + 0.03)) / (y * (2.43 * y + 0.59) + 0.14), 0.0, 1.0));
}

float luma(vec2 uv) {
    return luma_of(texture(hdr, uv).rgb);
}

void main() {
    vec3 linear = texture(hdr, v_uv).rgb;
    vec3 centre = linear_to_srgb(aces(linear * exposure));
#if FXAA
    vec2 texel = 1.0 / vec2(textureSize(hdr, 0));
    float nw = luma(v_uv + vec2(-1.0, -1.0) * texel);
    float ne = luma(v_uv + vec2(1.0, -1.0) * texel);
    float sw = luma(v_uv + vec2(-1.0, 1.0) * texel);
    float se = luma(v_uv + vec2(1.0, 1.0) * texel);
    float m = luma_of(linear);
    float luma_min = min(m, min(min(nw, ne), min(sw, se)));
    float luma_max = max(m, max(max(nw, ne), max(sw, se)));
    if (luma_max - luma_min >= max(0.0312, luma_max * 0.125)) {
        vec2 dir = vec2(-((nw + ne) - (sw + se)), (nw + sw) - (ne + se));
        float reduce = max((nw + ne + sw + se) * 0.25 * REDUCE_MUL, REDUCE_MIN);
        float scale = 1.0 / (min(abs(dir.x), abs(dir.y)) + reduce);
        dir = clamp(dir * scale, vec2(-SPAN_MAX), vec2(SPAN_MAX)) * texel;
        vec3 a = 0.5 * (display(v_uv + dir * (1.0 / 3.0 - 0.5)) + display(v_uv + dir * (2.0 / 3.0 - 0.5)));
        vec3 b = a * 0.5 + 0.25 * (display(v_uv - dir * 0.5) + display(v_uv + dir * 0.5));
        float lb = luma_of(srgb_to_linear(b) / exposure);
        centre = (lb < luma_min || lb > luma_max) ? a : b;
    }
#endif
    out_colour = vec4(centre, 1.0);
}
