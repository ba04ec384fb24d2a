// HUD panel texture (straight alpha, first row at the top).
uniform sampler2D panel;

in vec2 v_uv;
out vec4 out_colour;

void main() {
    out_colour = texture(panel, v_uv);
}
