// Soft round sprite, faded where it meets the surface behind it (soft particles); its HDR
// colour is tone-mapped like the scene's before it is blended on top (premultiplied alpha).
#include "common.glsl"

uniform float exposure;
uniform sampler2D depth_tex;  // reduced size: linear depth in g (0 = sky)
uniform vec2 viewport_size;
uniform float softness;   // metres over which a particle fades into the surface

in vec4 v_colour;
in float v_depth;
out vec4 out_colour;

void main() {
    vec2 c = gl_PointCoord * 2.0 - 1.0;
    float r2 = dot(c, c);
    if (r2 > 1.0) discard;
    float scene = texture(depth_tex, gl_FragCoord.xy / viewport_size).g;
    float soft = scene > 0.0 ? clamp((scene - v_depth) / softness, 0.0, 1.0) : 1.0;
    float alpha = v_colour.a * (1.0 - r2) * soft;
    out_colour = vec4(tone_map(v_colour.rgb, exposure) * alpha, alpha);
}
