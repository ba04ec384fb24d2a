// Edge-detect anti-aliasing (FXAA-style) of the tone-mapped image into the output, drawn over
// a plain copy of the image and only near geometric edges: the occlusion pass marks the
// quarter-size texels a silhouette or a crease runs through, edge_mark_vs.glsl marks the pixels
// around them in the output's depth buffer, and this pass's early depth test leaves out the
// rest (the copy keeps them). The textures are mip-mapped and the light is smooth, so the
// aliasing is at those edges; a software rasteriser runs both sides of every branch and does
// not stop at a discard, but it skips a block of pixels that all fail the early depth test.
// Where no depth buffer can be used (a window's), it runs on every pixel. Near an edge, the luma contrast of the
// four diagonal neighbours finds it, and a pixel on it is blended along it with two bilinear
// taps across it (FXAA's inner pair). The luma comes from the image's alpha (the shading pass
// writes it). The centre and its neighbours are read unfiltered (texelFetch), which on a
// software rasteriser costs a third of a filtered tap.
#include "common.glsl"

uniform sampler2D image;   // display colour (rgb), display luma (a); bilinear filtering

in vec2 v_uv;
out vec4 out_colour;

const float REDUCE_MIN = 1.0 / 128.0;
const float REDUCE_MUL = 1.0 / 8.0;
const float SPAN_MAX = 8.0;

void main() {
#if FXAA
    ivec2 size = textureSize(image, 0);
    ivec2 p = ivec2(v_uv * vec2(size));
    vec4 centre = texelFetch(image, p, 0);
    vec2 texel = 1.0 / vec2(size);
    // the neighbours' indices clamped to the image (an unfiltered read outside it is undefined)
    ivec2 low = max(p - 1, ivec2(0));
    ivec2 high = min(p + 1, size - 1);
    float nw = texelFetch(image, low, 0).a;
    float ne = texelFetch(image, ivec2(high.x, low.y), 0).a;
    float sw = texelFetch(image, ivec2(low.x, high.y), 0).a;
    float se = texelFetch(image, high, 0).a;
    float m = centre.a;
    float luma_min = min(m, min(min(nw, ne), min(sw, se)));
    float luma_max = max(m, max(max(nw, ne), max(sw, se)));
    vec2 dir = vec2(-((nw + ne) - (sw + se)), (nw + sw) - (ne + se));
    float reduce = max((nw + ne + sw + se) * 0.25 * REDUCE_MUL, REDUCE_MIN);
    float scale = 1.0 / (min(abs(dir.x), abs(dir.y)) + reduce);
    dir = clamp(dir * scale, vec2(-SPAN_MAX), vec2(SPAN_MAX)) * texel;
    vec2 uv = (vec2(p) + 0.5) * texel;
    vec3 along = 0.5 * (texture(image, uv + dir * (1.0 / 3.0 - 0.5)).rgb
                        + texture(image, uv + dir * (2.0 / 3.0 - 0.5)).rgb);
    bool edge = luma_max - luma_min >= max(0.0312, luma_max * 0.125);
    out_colour = vec4(edge ? along : centre.rgb, 1.0);
#else
    out_colour = vec4(texture(image, v_uv).rgb, 1.0);
#endif
}
