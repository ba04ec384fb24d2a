// Variance-shadow visibility, shared by the occlusion pass (the first QUARTER_SHADOWS slots,
// at quarter size) and the lighting pass (any further slots). Needs MAX_SHADOWED.
uniform sampler2D shadow_atlas;   // variance shadow maps: distance and its square
uniform vec3 shadow_light_pos[MAX_SHADOWED];
uniform float shadow_range[MAX_SHADOWED];     // m
uniform mat4 shadow_view_proj[MAX_SHADOWED];
uniform vec4 shadow_rect[MAX_SHADOWED];       // atlas uv offset (xy) and size (zw)

// Variance-shadow visibility (0..1) of world point ``world`` for shadow slot ``slot``.
float visibility(int slot, vec3 world) {
    vec4 clip = shadow_view_proj[slot] * vec4(world, 1.0);
    vec2 uv = clip.xy / clip.w * 0.5 + 0.5;
    if (clip.w <= 0.0 || any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0)))) return 1.0;
    vec2 moments = texture(shadow_atlas, shadow_rect[slot].xy + uv * shadow_rect[slot].zw).xy;
    float d = length(world - shadow_light_pos[slot]) / shadow_range[slot] - 0.002;
    if (d <= moments.x) return 1.0;
    float variance = max(moments.y - moments.x * moments.x, 2e-6);
    float delta = d - moments.x;
    float p = variance / (variance + delta * delta);
    return smoothstep(0.25, 1.0, p);  // cut the light-bleeding tail of Chebyshev's bound
}
