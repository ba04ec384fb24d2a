// Emissive colour (HDR) tone-mapped like the scene, blended on top of it (premultiplied alpha).
#include "common.glsl"

uniform float exposure;

in vec4 v_colour;
out vec4 out_colour;

void main() {
    out_colour = vec4(tone_map(v_colour.rgb, exposure) * v_colour.a, v_colour.a);
}
