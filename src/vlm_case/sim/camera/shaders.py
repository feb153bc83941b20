"""GLSL sources of the two passes (compiled per condition with #defines; see renderer).

Pass 1 (scene) writes linear radiance and the view distance (alpha; 0 marks sky). Pass 2
(post) adds the sky, fog, rain and the camera's exposure, noise and gamma. Lighting avoids
runtime loops over lights: the two streetlights nearest a fragment are found from its arc
length, and everything a condition does not use is left out by the preprocessor, since on a
CPU rasteriser both sides of a branch cost.
"""

from __future__ import annotations

_VARYINGS = """
out vec3 v_world;
out vec2 v_route;
out vec3 v_albedo;
out vec3 v_normal;
flat out float v_kind;
flat out float v_glow;
"""
"""What both vertex shaders hand the scene fragment shader."""

RIBBON_VERTEX = """
#version 330
uniform mat4 u_view_proj;
in vec3 in_position;
in vec2 in_route;
in float in_kind;
"""
RIBBON_VERTEX += _VARYINGS
RIBBON_VERTEX += """void main() {
    v_world = in_position;
    v_route = in_route;
    v_kind = in_kind;
    v_albedo = vec3(0.0);
    v_normal = vec3(0.0, 0.0, 1.0);
    v_glow = 0.0;
    gl_Position = u_view_proj * vec4(in_position, 1.0);
}
"""

BOX_VERTEX = """
#version 330
uniform mat4 u_view_proj;
in vec3 in_corner;
in vec3 in_face_normal;
in vec3 in_centre;
in vec3 in_size;
in float in_yaw;
in vec3 in_rgb;
in float in_glow;
in vec2 in_base_route;
"""
BOX_VERTEX += _VARYINGS
BOX_VERTEX += """void main() {
    vec3 local = in_corner * in_size;
    float c = cos(in_yaw), s = sin(in_yaw);
    vec3 turned = vec3(c * local.x - s * local.y, s * local.x + c * local.y, local.z);
    v_world = in_centre + turned;
    v_route = in_base_route + local.xy;
    v_albedo = in_rgb;
    v_normal = vec3(c * in_face_normal.x - s * in_face_normal.y,
                    s * in_face_normal.x + c * in_face_normal.y, in_face_normal.z);
    v_kind = 2.0;
    v_glow = in_glow;
    gl_Position = u_view_proj * vec4(v_world, 1.0);
}
"""

SCENE_FRAGMENT = """
in vec3 v_world;
in vec2 v_route;
in vec3 v_albedo;
in vec3 v_normal;
flat in float v_kind;
flat in float v_glow;
uniform vec3 u_camera;
uniform vec3 u_camera_route;     // s, d, height of the camera in the road frame
uniform vec3 u_sun_direction;
uniform vec3 u_sun_rgb;
uniform vec3 u_ambient_rgb;
uniform vec3 u_sky_zenith;
uniform vec3 u_sky_horizon;
uniform vec3 u_asphalt;
uniform vec3 u_verge;
uniform float u_lane_width;
uniform vec2 u_edge_lines;       // right and left outer edge-line indices
uniform float u_seed;
uniform float u_wetness;
uniform float u_puddles;
uniform float u_snow;
uniform vec2 u_snow_spans[4];    // course arc lengths (from, to) of snow; none: everywhere
uniform int u_snow_span_count;
uniform vec2 u_wet_spans[4];     // the same for the wet road
uniform int u_wet_span_count;
uniform vec3 u_head_position;
uniform vec3 u_head_direction;
uniform vec2 u_head;             // intensity, range (m)
uniform vec4 u_street;           // intensity, spacing (m), lamp d (m), lamp height (m)
uniform vec3 u_street_rgb;
uniform float u_tail;
out vec4 f_colour;

float hash(vec2 p) {
    p = fract(p * vec2(0.1031, 0.1030) + u_seed * 0.013);
    p += dot(p, p.yx + 33.33);
    return fract((p.x + p.y) * p.x);
}
float noise(vec2 p) {
    vec2 i = floor(p);
    vec2 f = fract(p);
    f = f * f * (3.0 - 2.0 * f);
    return mix(mix(hash(i), hash(i + vec2(1.0, 0.0)), f.x),
               mix(hash(i + vec2(0.0, 1.0)), hash(i + vec2(1.0, 1.0)), f.x), f.y);
}

// 1 on the stretches given (0.5 at a boundary, over 3 m), everywhere when none is.
float on_spans(vec2 spans[4], int count, float s) {
    if (count == 0) return 1.0;
    float inside = 0.0;
    for (int i = 0; i < 4; ++i) {
        float here = smoothstep(spans[i].x - 1.5, spans[i].x + 1.5, s)
            * (1.0 - smoothstep(spans[i].y - 1.5, spans[i].y + 1.5, s));
        inside = max(inside, i < count ? here : 0.0);
    }
    return inside;
}

void main() {
    vec2 sd = v_route;
    float road = 1.0 - step(0.5, v_kind);
    float verge = step(0.5, v_kind) * (1.0 - step(1.5, v_kind));
    float object = step(1.5, v_kind);
    float patches = noise(sd * vec2(0.15, 0.6));
    float grain = noise(sd * vec2(3.0, 5.0));

    // Markings: boundary n sits at d = (n - 0.5) w; solid at the outer edges, dashed between.
    float t = sd.y / u_lane_width + 0.5;
    float n = floor(t + 0.5);
    float across = abs(t - n) * u_lane_width;
    float aa = max(fwidth(sd.y), 0.01);
    float line = 1.0 - smoothstep(0.075 - aa, 0.075 + aa, across);
    float outer = step(n, u_edge_lines.x) + step(u_edge_lines.y, n);
    float inside = step(u_edge_lines.x, n) * step(n, u_edge_lines.y);
    float dash = max(outer, step(fract(sd.x / 12.0), 0.33));
    float marking = road * line * dash * inside;

    vec3 asphalt = u_asphalt * (0.8 + 0.35 * patches) * (0.9 + 0.2 * grain);
    vec3 albedo = mix(asphalt, vec3(0.75), marking * (0.85 + 0.15 * grain));
    vec3 grass = u_verge * (0.65 + 0.6 * patches) * (0.85 + 0.3 * grain);
    albedo = mix(albedo, grass, verge);
    albedo = mix(albedo, v_albedo, object);
    vec3 normal = normalize(v_normal);
    float specular = 0.0;

#ifdef SNOW
    // Snow and slush: white cover, darker wheel tracks in every lane, lines mostly buried.
    float in_lane = (fract(t) - 0.5) * u_lane_width;
    float rut = exp(-pow(abs(in_lane) - 0.8, 2.0) / 0.08) * (0.6 + 0.4 * patches);
    vec3 snow = vec3(0.8, 0.82, 0.86) * (0.9 + 0.15 * grain);
    vec3 slush = vec3(0.3, 0.31, 0.33) * (0.8 + 0.4 * grain);
    vec3 covered = mix(snow, slush, rut * road) ;
    covered = mix(covered, vec3(0.75), marking * 0.15);
    float snow_here = u_snow * on_spans(u_snow_spans, u_snow_span_count, sd.x);
    float cover = snow_here * mix(1.0, smoothstep(0.1, 0.6, normal.z), object);
    albedo = mix(albedo, covered, cover);
    specular += 0.25 * snow_here * rut * road;
#endif

#ifdef WET
    // Wet: darker surfaces, glossy road with puddles.
    float puddle = smoothstep(0.55, 0.75, patches + 0.35 * u_puddles);
    float wet_here = u_wetness * on_spans(u_wet_spans, u_wet_span_count, sd.x);
    albedo *= mix(1.0, 0.55, wet_here * (1.0 - object));
    specular += wet_here * road * (0.35 + 0.65 * puddle);
#endif

    vec3 to_camera = u_camera - v_world;
    float distance = length(to_camera);
    vec3 view = to_camera / distance;
    vec3 light = u_ambient_rgb * (0.65 + 0.35 * normal.z);
    light += u_sun_rgb * max(dot(normal, u_sun_direction), 0.0);

#ifdef HEADLIGHTS
    vec3 beam = v_world - u_head_position;
    float beam_distance = length(beam);
    vec3 beam_direction = beam / beam_distance;
    float cone = smoothstep(0.80, 0.93, dot(beam_direction, u_head_direction));
    float falloff = u_head.x / (1.0 + beam_distance * beam_distance / (u_head.y * u_head.y));
    light += vec3(1.0, 0.96, 0.88) * 2.5 * cone * falloff * max(dot(normal, -beam_direction), 0.0);
#endif

    vec3 reflected = vec3(0.0);
#ifdef STREETLIGHTS
    // The two lamps nearest along the road, in the road frame (s, d, z).
    float k = floor(sd.x / u_street.y);
    vec3 here = vec3(sd, v_world.z);
    vec3 view_road = normalize(u_camera_route - here);
    for (int j = 0; j < 2; j++) {
        vec3 lamp = vec3((k + float(j)) * u_street.y, u_street.z, u_street.w);
        vec3 to_lamp = lamp - here;
        float r2 = dot(to_lamp, to_lamp);
        vec3 l = to_lamp * inversesqrt(r2);
        float pool = u_street.x * 50.0 / (r2 + 4.0);
        light += u_street_rgb * pool * max(dot(normal, l), 0.0);
        vec3 half_vector = normalize(l + view_road);
        reflected += u_street_rgb * pool * 3.0 * pow(max(half_vector.z, 0.0), 60.0);
    }
#endif

    vec3 colour = albedo * light;
#ifdef WET
    vec3 mirror = reflect(-view, vec3(0.0, 0.0, 1.0));
    vec3 sky = mix(u_sky_horizon, u_sky_zenith, sqrt(max(mirror.z, 0.0)));
    float fresnel = 0.04 + 0.96 * pow(1.0 - max(view.z, 0.0), 5.0);
    colour += specular * (fresnel * sky * 1.5 + reflected);
#else
    colour += specular * reflected;
#endif
    float lamp_glow = step(0.5, v_glow) * (1.0 - step(1.5, v_glow));
    float tail_glow = step(1.5, v_glow);
    colour += v_albedo * (lamp_glow * u_street.x * 8.0 + tail_glow * u_tail * 4.0);
    f_colour = vec4(colour, distance);
}
"""

POST_VERTEX = """
#version 330
in vec2 in_corner;
out vec2 v_uv;
void main() {
    v_uv = in_corner * 0.5 + 0.5;
    gl_Position = vec4(in_corner, 0.0, 1.0);
}
"""

POST_FRAGMENT = """
in vec2 v_uv;
uniform sampler2D u_scene;
uniform vec2 u_size;
uniform vec3 u_right;
uniform vec3 u_up;
uniform vec3 u_forward;
uniform vec2 u_tan_half_fov;
uniform vec3 u_sky_zenith;
uniform vec3 u_sky_horizon;
uniform vec3 u_sun_direction;
uniform vec3 u_sun_rgb;
uniform vec3 u_fog_rgb;
uniform vec2 u_fog;              // extinction (1/m), start (m)
uniform float u_veil;            // headlight glow in fog
uniform float u_rain;
uniform float u_seed;
uniform float u_exposure;
out vec4 f_colour;

float hash1(float x) {
    x = fract(x * 0.1031 + u_seed * 0.017);
    x *= x + 33.33;
    return fract(x * (x + x));
}
float hash2(vec2 p) {
    p = fract(p * vec2(0.1031, 0.1030) + u_seed * 0.011);
    p += dot(p, p.yx + 33.33);
    return fract((p.x + p.y) * p.x);
}

vec3 fogged(vec3 colour, float depth, vec2 uv) {
#ifdef FOG
    float transmission = exp(-u_fog.x * max(depth - u_fog.y, 0.0));
    vec2 centre = uv - vec2(0.5, 0.35);
    float veil = u_veil * exp(-dot(centre, centre) * 6.0);
    colour = mix(u_fog_rgb + veil, colour, transmission);
#endif
    return colour;
}

vec3 shade(vec2 uv) {
    vec4 scene = texture(u_scene, uv);
    vec3 ray = normalize(u_forward + (uv.x * 2.0 - 1.0) * u_tan_half_fov.x * u_right
                         + (uv.y * 2.0 - 1.0) * u_tan_half_fov.y * u_up);
    float elevation = max(ray.z, 0.0);
    vec3 sky = mix(u_sky_horizon, u_sky_zenith, sqrt(elevation));
#ifdef SUN
    sky += u_sun_rgb * 0.6 * pow(max(dot(ray, u_sun_direction), 0.0), 400.0);
#endif
    float is_sky = 1.0 - step(1e-4, scene.a);
    return fogged(mix(scene.rgb, sky, is_sky), mix(scene.a, 5000.0, is_sky), uv);
}

void main() {
    vec2 uv = v_uv;
    vec3 colour = shade(uv);
#ifdef RAIN
    // Lens droplets: a cell grid, some cells hold a drop that refracts a blurred view.
    vec2 cell_coord = uv * vec2(u_size.x / u_size.y, 1.0) * 9.0;
    vec2 cell = floor(cell_coord);
    float cell_hash = hash2(cell);  // one hash per cell; the drop's numbers derive from it
    vec2 centre_offset = vec2(fract(cell_hash * 17.17), fract(cell_hash * 31.31)) - 0.5;
    vec2 inside = fract(cell_coord) - 0.5 - centre_offset * 0.5;
    float radius = 0.12 + 0.22 * fract(cell_hash * 57.57);
    float drop = step(fract(cell_hash * 91.91), 0.35 * u_rain)
        * (1.0 - smoothstep(radius * 0.8, radius, length(inside)));
    vec2 refracted = uv - inside * 0.08;
    vec4 behind = texture(u_scene, refracted);  // where the drop shows sky, keep the sky
    float solid = step(1e-4, behind.a);
    vec3 through = mix(colour, fogged(behind.rgb, behind.a, refracted), solid) * 1.15;
    colour = mix(colour, through, drop);
    // Streaks: slanted, sheared pixel columns lit for a random stretch.
    vec2 pixel = uv * vec2(u_size.x / u_size.y, 1.0) * 720.0;  // 720p units: any size
    float streaks = 0.0;
    for (int layer = 0; layer < 2; layer++) {
        float scale = layer == 0 ? 1.0 : 2.3;
        vec2 q = vec2(pixel.x + 0.18 * pixel.y, pixel.y) / scale;
        float column = floor(q.x / 3.0);
        float h = hash1(column + float(layer) * 101.0);
        float along = fract(q.y / (90.0 + 140.0 * h) + h * 13.0);
        float on = step(1.0 - 0.15 * u_rain, hash1(column * 1.37 + 5.0 + float(layer) * 17.0));
        float across = 1.0 - abs(fract(q.x / 3.0) - 0.5) * 2.0;
        float stretch = smoothstep(0.0, 0.05, along) * (1.0 - smoothstep(0.25, 0.4, along));
        streaks += on * across * stretch;
    }
    colour = colour * (1.0 - 0.3 * u_rain) + streaks * 0.12 * (0.3 + u_sky_horizon.g);
#endif
    colour *= u_exposure;
    colour = colour / (1.0 + colour * 0.35);           // soft shoulder
    colour = sqrt(clamp(colour, 0.0, 1.0));                // display gamma 2
    colour += (hash2(uv * u_size) - 0.5) / 128.0;         // sensor noise
    f_colour = vec4(colour, 1.0);
}
"""
