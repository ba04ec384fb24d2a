// Soft round sprite, faded where it meets the surface behind it (soft particles); its HDR
// colour is tone-mapped like the scene's before it is blended on top (premultiplied alpha).
// A lump is shaded as a small wet sphere lit from above and in front, with a firm edge; a puff of
// haze is a soft Gaussian.
#include "common.glsl"

uniform float exposure;
uniform sampler2D depth_tex;  // reduced size: linear depth in g (0 = sky)
uniform vec2 viewport_size;
uniform float softness;   // metres over which a particle fades into the surface

in vec4 v_colour;
in float v_depth;
in float v_solid;
out vec4 out_colour;

void main() {
    vec2 c = gl_PointCoord * 2.0 - 1.0;
    float r2 = dot(c, c);
    if (r2 > 1.0) discard;
    float scene = texture(depth_tex, gl_FragCoord.xy / viewport_size).g;
    float soft = scene > 0.0 ? clamp((scene - v_depth) / softness, 0.0, 1.0) : 1.0;
    vec3 normal = vec3(c.x, -c.y, sqrt(1.0 - r2));  // view space; point coordinates run down
    vec3 key = normalize(vec3(-0.3, 0.6, 0.75));
    float lit = 0.45 + 0.75 * max(dot(normal, key), 0.0);
    // wet concrete glints: a Blinn-Phong highlight of the key light seen from the front
    float glint = pow(max(dot(normal, normalize(key + vec3(0.0, 0.0, 1.0))), 0.0), 12.0);
    vec3 rgb = mix(v_colour.rgb, v_colour.rgb * lit + 0.08 * glint, v_solid);
    float cover = mix(exp(-3.0 * r2) * (1.0 - r2), 1.0 - smoothstep(0.6, 1.0, r2), v_solid);
    float alpha = v_colour.a * cover * soft;
    out_colour = vec4(tone_map(rgb, exposure) * alpha, alpha);
}
