// The concrete along this pixel's view ray through the jet (see simulator/render/jet.py):
// the ray's closest approach to the axis, b, at distance z from the nozzle, where the mass
// profile's standard deviation is sigma; optical depth extinction * exp(-b^2 / 2 sigma^2) /
// (sigma sin(theta)), theta the ray's angle to the axis. Faded into the surface behind it.
#include "common.glsl"

uniform float exposure;
uniform sampler2D depth_tex;  // reduced size: linear depth in g (0 = sky)
uniform vec2 viewport_size;
uniform float softness;       // metres
uniform vec3 eye;
uniform vec3 apex;            // the nozzle, m
uniform vec3 axis;            // unit
uniform float jet_length;     // nozzle to hit point, m
uniform float tan_half;
uniform float sigma_ratio;
uniform float bore_sigma;     // the profile's standard deviation at the nozzle, m
uniform float extinction;     // 3 / d * Q / (v sqrt(2 pi)), m
uniform vec3 colour;          // linear rgb (HDR)
uniform float time_s;
uniform float speed;          // exit speed, m/s

in vec3 v_world;
in float v_depth;
out vec4 out_colour;

void main() {
    vec3 ray = normalize(v_world - eye);
    vec3 w = eye - apex;
    float c = dot(ray, axis);
    float sin2 = max(1.0 - c * c, 0.0025);  // a ray along the axis: as if at about 3 degrees
    // the ray's point closest to the axis (the axis's point z from the nozzle, clamped to the jet)
    float z = clamp((dot(axis, w) - c * dot(ray, w)) / sin2, 0.0, jet_length);
    vec3 on_axis = apex + z * axis;
    vec3 off = eye + max(dot(on_axis - eye, ray), 0.0) * ray - on_axis;
    float b2 = dot(off, off);
    float sigma = bore_sigma + sigma_ratio * tan_half * z;
    float edge = tan_half * z + bore_sigma / sigma_ratio;  // the cone's radius there, past the bore
    float profile = exp(-0.5 * b2 / (sigma * sigma)) * (1.0 - smoothstep(0.85, 1.1, sqrt(b2) / edge));
    // streaks moving out at the exit speed, so the stream reads as flowing
    float streak = 0.85 + 0.15 * sin(40.0 * (z - speed * time_s) + 7.0 * sin(13.0 * z));
    float tau = extinction * profile * streak / (sigma * sqrt(sin2));
    float scene = texture(depth_tex, gl_FragCoord.xy / viewport_size).g;
    float soft = scene > 0.0 ? clamp((scene - v_depth) / softness, 0.0, 1.0) : 1.0;
    float alpha = (1.0 - exp(-tau)) * soft;
    out_colour = vec4(tone_map(colour, exposure) * alpha, alpha);
}
