// Emissive colour straight into the HDR target (premultiplied alpha).
in vec4 v_colour;
out vec4 out_colour;

void main() {
    out_colour = vec4(v_colour.rgb * v_colour.a, v_colour.a);
}
