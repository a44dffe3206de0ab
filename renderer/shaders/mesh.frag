#version 330 core
// Albedo (material factor × texture × vertex colour, sRGB) times the interpolated irradiance.
struct Material {
    vec3 emissive_factor;
    vec4 base_color_factor;
    float metallic_factor;
    float roughness_factor;
#ifdef HAS_BASE_COLOR_TEX
    sampler2D base_color_texture;
#endif
};

uniform Material material;

in vec3 irradiance;
#ifdef TEXCOORD_0_LOC
in vec2 uv_0;
#endif
#ifdef COLOR_0_LOC
in vec4 color_multiplier;
#endif

out vec4 frag_color;

void main()
{
    vec4 albedo = material.base_color_factor;
#ifdef HAS_BASE_COLOR_TEX
    albedo *= texture(material.base_color_texture, uv_0);
#endif
#ifdef COLOR_0_LOC
    albedo *= color_multiplier;
#endif
    vec3 linear = pow(albedo.rgb, vec3(2.2)) * irradiance;
    frag_color = vec4(clamp(pow(linear, vec3(1.0 / 2.2)), 0.0, 1.0), 1.0);
}
