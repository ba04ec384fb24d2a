// Separable Gaussian blur of the shadow moments inside one atlas tile (9 taps through 5
// bilinear fetches), clamped to the tile so neighbouring lights do not bleed in.
uniform sampler2D source;
uniform vec2 step_uv;     // one texel along the blur direction
uniform vec4 tile;        // uv min (xy) and max (zw) of the tile

out vec2 out_moments;

vec2 fetch(vec2 uv) {
    return texture(source, clamp(uv, tile.xy, tile.zw)).xy;
}

void main() {
    vec2 uv = gl_FragCoord.xy / vec2(textureSize(source, 0));
    const float w0 = 0.2270270270;
    const float w1 = 0.3162162162;
    const float w2 = 0.0702702703;
    const float o1 = 1.3846153846;
    const float o2 = 3.2307692308;
    vec2 sum = fetch(uv) * w0;
    sum += (fetch(uv + step_uv * o1) + fetch(uv - step_uv * o1)) * w1;
    sum += (fetch(uv + step_uv * o2) + fetch(uv - step_uv * o2)) * w2;
    out_moments = sum;
}
