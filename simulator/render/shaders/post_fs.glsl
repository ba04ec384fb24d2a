// Edge-detect anti-aliasing (FXAA-style) of the tone-mapped image into the output: the luma
// contrast of the neighbours finds edges, and a pixel on one is blended along the edge. The
// luma comes from the image's alpha (the shading pass writes it), so the edge search reads
// one channel per tap; pixels off edges (whole blocks of them) skip the blend.
#include "common.glsl"

uniform sampler2D image;   // display colour (rgb), display luma (a)

in vec2 v_uv;
out vec4 out_colour;

const float REDUCE_MIN = 1.0 / 128.0;
const float REDUCE_MUL = 1.0 / 8.0;
const float SPAN_MAX = 8.0;

void main() {
    vec4 centre = texture(image, v_uv);
#if FXAA
    vec2 texel = 1.0 / vec2(textureSize(image, 0));
    float nw = texture(image, v_uv + vec2(-1.0, -1.0) * texel).a;
    float ne = texture(image, v_uv + vec2(1.0, -1.0) * texel).a;
    float sw = texture(image, v_uv + vec2(-1.0, 1.0) * texel).a;
    float se = texture(image, v_uv + vec2(1.0, 1.0) * texel).a;
    float m = centre.a;
    float luma_min = min(m, min(min(nw, ne), min(sw, se)));
    float luma_max = max(m, max(max(nw, ne), max(sw, se)));
    if (luma_max - luma_min >= max(0.0312, luma_max * 0.125)) {
        vec2 dir = vec2(-((nw + ne) - (sw + se)), (nw + sw) - (ne + se));
        float reduce = max((nw + ne + sw + se) * 0.25 * REDUCE_MUL, REDUCE_MIN);
        float scale = 1.0 / (min(abs(dir.x), abs(dir.y)) + reduce);
        dir = clamp(dir * scale, vec2(-SPAN_MAX), vec2(SPAN_MAX)) * texel;
        vec3 a = 0.5 * (texture(image, v_uv + dir * (1.0 / 3.0 - 0.5)).rgb
                        + texture(image, v_uv + dir * (2.0 / 3.0 - 0.5)).rgb);
        vec3 b = a * 0.5 + 0.25 * (texture(image, v_uv - dir * 0.5).rgb
                                   + texture(image, v_uv + dir * 0.5).rgb);
        float lb = luminance(b);
        centre.rgb = (lb < luma_min || lb > luma_max) ? a : b;
    }
#endif
    out_colour = vec4(centre.rgb, 1.0);
}
