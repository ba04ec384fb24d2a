// Depth-aware blur of the occlusion over 4x4 texels with four bilinear taps (each averages a
// 2x2 block), which removes the per-pixel kernel rotation noise; taps from a much nearer or
// farther surface are dropped so occlusion does not smear across depth edges.
uniform sampler2D ao;
uniform sampler2D normal_depth;

in vec2 v_uv;
out float out_ao;

void main() {
    vec2 texel = 1.0 / vec2(textureSize(ao, 0));
    float centre = texture(normal_depth, v_uv).w;
    float sum = 0.0;
    float weight = 1e-4;
    for (int i = 0; i < 4; ++i) {
        vec2 offset = vec2(i & 1, i >> 1) * 2.0 - 1.0;
        vec2 uv = v_uv + offset * texel;
        float d = texture(normal_depth, uv).w;
        float w = abs(d - centre) < 0.1 * centre ? 1.0 : 0.0;
        sum += texture(ao, uv).r * w;
        weight += w;
    }
    out_ao = weight > 0.5 ? sum / weight : texture(ao, v_uv).r;
}
