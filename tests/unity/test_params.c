/* Unity tests of the host ports' parameter set (firmware/ports/common/nsm_params.c), both variants. */
/* The Makefile links the core and tests/support only: the module under test is compiled in here. */
#include "../../firmware/ports/common/nsm_params.c"

#include <stdio.h>
#include <string.h>

#include "test_util.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

static nsm_params p;

static double get(const char *k)
{
    double v = -12345.0;
    TEST_ASSERT_EQUAL_INT_MESSAGE(NSM_PARAMS_OK, nsm_params_get(&p, k, &v), k);
    return v;
}

static void test_params_defaults_apply_to_exactly_the_default_config(void)
{
    nsm_app_config want, got;
    nsm_params_init(&p);
    nsm_app_default_config(&want);
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_apply(&p, &got));
    TEST_ASSERT_EQUAL_MEMORY(&want, &got, sizeof want);
    TEST_ASSERT_EQUAL_STRING("", nsm_params_error(&p));
}

static void test_params_defaults_read_as_short_decimals(void)
{
    nsm_params_init(&p);
    TEST_ASSERT_EQUAL_DOUBLE(2.0, get("preset"));
    TEST_ASSERT_EQUAL_DOUBLE(0.0, get("law"));
    TEST_ASSERT_EQUAL_DOUBLE(18.4, get("kd1"));
    TEST_ASSERT_EQUAL_DOUBLE(0.92, get("ki1"));
    TEST_ASSERT_EQUAL_DOUBLE(0.35, get("l2_est"));
    TEST_ASSERT_EQUAL_DOUBLE(1.0, get("est_scale"));
    TEST_ASSERT_EQUAL_DOUBLE(-3.1, get("q1_min"));
    TEST_ASSERT_EQUAL_DOUBLE(0.82, get("r_max"));
    TEST_ASSERT_EQUAL_DOUBLE(2.0, get("approach_s"));
    TEST_ASSERT_EQUAL_DOUBLE(0.5, get("hold_s"));
    TEST_ASSERT_EQUAL_DOUBLE(3.0, get("feedback_timeout_ticks"));
}

static void test_params_has_every_required_key_once_with_help_and_unit(void)
{
    static const char *const required[] = {
        "preset", "law", "kd1", "kd2", "alpha1", "alpha2", "ki1", "ki2", "kappa", "gamma", "lambda",
        "sigma_smooth", "est_scale", "l1_est", "l2_est", "tau_max1", "tau_max2", "sin_q2_min", "w_max",
        "sigma_max", "gamma_theta", "offset_x", "offset_y", "approach_s", "hold_s", "laps", "reset_weights",
        "feedback_timeout_ticks", "heartbeat_timeout_ticks", "enable_timeout_ticks", "status_period_ticks",
        "telemetry_period_ticks", "q1_min", "q1_max", "q2_min", "q2_max", "r_min", "r_max"};
    for (size_t i = 0; i < sizeof required / sizeof required[0]; i++)
        TEST_ASSERT_TRUE_MESSAGE(nsm_params_index(required[i]) >= 0, required[i]);
    for (int i = 0; i < NSM_PARAMS_COUNT; i++) {
        TEST_ASSERT_NOT_NULL(nsm_params_name(i));
        TEST_ASSERT_TRUE(strlen(nsm_params_help(i)) > 5u);
        TEST_ASSERT_TRUE(strlen(nsm_params_unit(i)) > 0u);
        TEST_ASSERT_EQUAL_INT(i, nsm_params_index(nsm_params_name(i)));
    }
    TEST_ASSERT_NULL(nsm_params_name(NSM_PARAMS_COUNT));
    TEST_ASSERT_NULL(nsm_params_name(-1));
    TEST_ASSERT_EQUAL_INT(-1, nsm_params_index("nope"));
}

static void test_params_set_get_round_trip_and_apply_converts(void)
{
    nsm_app_config cfg;
    nsm_params_init(&p);
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "kd1", 123.25));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "law", 3));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "approach_s", 1.5));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "hold_s", 0));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "laps", 4));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "offset_y", -0.01));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "reset_weights", 0));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "status_period_ticks", 20));
    TEST_ASSERT_EQUAL_DOUBLE(123.25, get("kd1"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_apply(&p, &cfg));
    TEST_ASSERT_EQUAL_DOUBLE(123.25, tu_d(cfg.ctrl.kd[0]));
    TEST_ASSERT_EQUAL_INT(NSM_LAW_JT_PD, cfg.ctrl.law);
    TEST_ASSERT_EQUAL_UINT32(1500000u, cfg.approach_us);
    TEST_ASSERT_EQUAL_UINT32(0u, cfg.hold_us);
    TEST_ASSERT_EQUAL_UINT32(4u, cfg.laps);
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-9, 2e-5), -0.01, tu_d(cfg.start_offset_m.v[1]));
    TEST_ASSERT_EQUAL_INT(0, cfg.reset_weights_at_tracking);
    TEST_ASSERT_EQUAL_UINT32(20u, cfg.status_period_ticks);
    {
        nsm_app app;
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_app_init(&app, &cfg));
    }
}

static void test_params_rejects_unknown_key_and_bad_values_leaving_the_set_unchanged(void)
{
    nsm_params before;
    nsm_params_init(&p);
    before = p;
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_KEY, nsm_params_set(&p, "kd3", 1.0));
    TEST_ASSERT_NOT_NULL(strstr(nsm_params_error(&p), "kd3"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_KEY, nsm_params_set(&p, NULL, 1.0));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set(&p, "kd1", -1.0));
    TEST_ASSERT_NOT_NULL(strstr(nsm_params_error(&p), "out of range"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set(&p, "lambda", 0.0)); /* (0, ...] */
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set(&p, "law", 4));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set(&p, "law", 1.5));
    TEST_ASSERT_NOT_NULL(strstr(nsm_params_error(&p), "integer"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set(&p, "preset", NSM_PRESET_COUNT));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set(&p, "kd1", NAN));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set(&p, "kd1", INFINITY));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set(&p, "approach_s", 0.0));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set(&p, "approach_s", 1e-7)); /* < 1 us */
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set(&p, "tick_us", 50));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set(&p, "feedback_timeout_ticks", 0));
    TEST_ASSERT_EQUAL_MEMORY(before.v, p.v, sizeof p.v);
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_KEY, nsm_params_get(&p, "kd3", NULL));
}

static void test_params_value_below_the_fixed_point_resolution_is_rejected_only_in_fixed(void)
{
    nsm_params_init(&p);
    TEST_ASSERT_EQUAL_INT(TU_FIXED ? NSM_PARAMS_ERR_VALUE : NSM_PARAMS_OK, nsm_params_set(&p, "ki1", 1e-6));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "ki1", 0.0));
}

static void test_params_preset_reloads_gains_but_keeps_law_and_estimated_lengths(void)
{
    nsm_app_config cfg;
    nsm_ctrl_config a;
    nsm_params_init(&p);
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "law", 2));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "est_scale", 0.1));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "kd1", 5));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "lambda", 7));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "preset", NSM_PRESET_PAPER_A));
    TEST_ASSERT_EQUAL_DOUBLE(11.0, get("kd1"));
    TEST_ASSERT_EQUAL_DOUBLE(100.0, get("lambda"));
    TEST_ASSERT_EQUAL_DOUBLE(0.0, get("sigma_smooth"));
    TEST_ASSERT_EQUAL_DOUBLE(2.0, get("law"));
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, 0.05, get("l1_est"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_apply(&p, &cfg));
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_preset(NSM_PRESET_PAPER_A, &a));
    TEST_ASSERT_EQUAL_MEMORY(&a.kd, &cfg.ctrl.kd, sizeof a.kd);
    TEST_ASSERT_EQUAL_MEMORY(&a.alpha, &cfg.ctrl.alpha, sizeof a.alpha);
    TEST_ASSERT_EQUAL_MEMORY(&a.ki, &cfg.ctrl.ki, sizeof a.ki);
    TEST_ASSERT_TRUE(a.kappa == cfg.ctrl.kappa && a.gamma == cfg.ctrl.gamma && a.lambda == cfg.ctrl.lambda);
    TEST_ASSERT_EQUAL_INT(NSM_LAW_PD, cfg.ctrl.law);
    /* A single gain after the preset overrides it. */
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "kd2", 9.5));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_apply(&p, &cfg));
    TEST_ASSERT_EQUAL_DOUBLE(9.5, tu_d(cfg.ctrl.kd[1]));
}

static void test_params_est_scale_sets_both_estimated_lengths(void)
{
    nsm_app_config cfg;
    nsm_params_init(&p);
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "est_scale", 1.9));
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, 0.95, get("l1_est"));
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, 0.665, get("l2_est"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_apply(&p, &cfg));
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-6, 2e-5), 0.95, tu_d(cfg.ctrl.geom_est.l1_m));
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-6, 2e-5), 0.665, tu_d(cfg.ctrl.geom_est.l2_m));
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-6, 2e-5), 0.5, tu_d(cfg.ctrl.geom_nominal.l1_m)); /* nominal kept */
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set(&p, "est_scale", 0.0));
}

static void test_params_text_values_accept_numbers_and_names(void)
{
    nsm_params_init(&p);
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set_text(&p, "preset", "paper-b"));
    TEST_ASSERT_EQUAL_DOUBLE(1.0, get("preset"));
    TEST_ASSERT_EQUAL_DOUBLE(15.0, get("kd1"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set_text(&p, "law", "jt_pd"));
    TEST_ASSERT_EQUAL_DOUBLE(3.0, get("law"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set_text(&p, "law", "adaptive"));
    TEST_ASSERT_EQUAL_DOUBLE(1.0, get("law"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set_text(&p, "kd2", "2.5e1"));
    TEST_ASSERT_EQUAL_DOUBLE(25.0, get("kd2"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set_text(&p, "kd2", "12abc"));
    TEST_ASSERT_NOT_NULL(strstr(nsm_params_error(&p), "not a number"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_set_text(&p, "law", "pid"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_KEY, nsm_params_set_text(&p, "nope", "1"));
}

static void test_params_assign_parses_key_equals_value(void)
{
    nsm_params_init(&p);
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_assign(&p, "kd1=12"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_assign(&p, "  kd2 =  3.5 "));
    TEST_ASSERT_EQUAL_DOUBLE(12.0, get("kd1"));
    TEST_ASSERT_EQUAL_DOUBLE(3.5, get("kd2"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_SYNTAX, nsm_params_assign(&p, "kd1"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_SYNTAX, nsm_params_assign(&p, "=3"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_SYNTAX, nsm_params_assign(&p, "kd1="));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_SYNTAX, nsm_params_assign(&p, "kd1=3=4"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_SYNTAX, nsm_params_assign(&p, "k d1=3"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_SYNTAX, nsm_params_assign(&p, ""));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_KEY, nsm_params_assign(&p, "kd9=3"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_assign(&p, "kd1=-3"));
}

static void test_params_load_text_skips_comments_and_reports_the_bad_line(void)
{
    const char *good = "# gains\n\npreset = 0\r\nkd1 = 12   # joint 1\n  law=pd\nest_scale = 0.1\n";
    const char *bad = "kd1 = 1\n# fine\nkd2 3\nkd1 = 99\n";
    nsm_params_init(&p);
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_load_text(&p, good, "good.cfg"));
    TEST_ASSERT_EQUAL_DOUBLE(0.0, get("preset"));
    TEST_ASSERT_EQUAL_DOUBLE(12.0, get("kd1"));
    TEST_ASSERT_EQUAL_DOUBLE(2.0, get("law"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_SYNTAX, nsm_params_load_text(&p, bad, "bad.cfg"));
    TEST_ASSERT_NOT_NULL_MESSAGE(strstr(nsm_params_error(&p), "bad.cfg:3:"), nsm_params_error(&p));
    TEST_ASSERT_EQUAL_DOUBLE(1.0, get("kd1")); /* lines before the bad one stay applied, after it not */
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_KEY, nsm_params_load_text(&p, "kd1 = 2\nbogus = 1\n", "k.cfg"));
    TEST_ASSERT_NOT_NULL(strstr(nsm_params_error(&p), "k.cfg:2: unknown key 'bogus'"));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_VALUE, nsm_params_load_text(&p, "law = 9", "v.cfg"));
    TEST_ASSERT_NOT_NULL(strstr(nsm_params_error(&p), "v.cfg:1: law"));
}

static void test_params_load_file_reads_a_file_and_reports_missing_ones(void)
{
    const char *path = "/tmp/nsm_test_params_" NSM_VARIANT_NAME ".cfg";
    FILE *f = fopen(path, "w");
    TEST_ASSERT_NOT_NULL(f);
    fputs("# test\nkd1 = 44\nlaps = 3\n\nhold_s = 0.25", f); /* no final newline */
    TEST_ASSERT_EQUAL_INT(0, fclose(f));
    nsm_params_init(&p);
    TEST_ASSERT_EQUAL_INT_MESSAGE(NSM_PARAMS_OK, nsm_params_load_file(&p, path), nsm_params_error(&p));
    TEST_ASSERT_EQUAL_DOUBLE(44.0, get("kd1"));
    TEST_ASSERT_EQUAL_DOUBLE(3.0, get("laps"));
    TEST_ASSERT_EQUAL_DOUBLE(0.25, get("hold_s"));
    f = fopen(path, "w");
    TEST_ASSERT_NOT_NULL(f);
    fputs("kd1 = 1\nkd2 == 2\n", f);
    TEST_ASSERT_EQUAL_INT(0, fclose(f));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_SYNTAX, nsm_params_load_file(&p, path));
    TEST_ASSERT_NOT_NULL(strstr(nsm_params_error(&p), ".cfg:2:"));
    (void)remove(path);
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_IO, nsm_params_load_file(&p, path));
    TEST_ASSERT_NOT_NULL(strstr(nsm_params_error(&p), "cannot open"));
}

static void test_params_apply_rejects_inconsistent_combinations(void)
{
    nsm_app_config cfg;
    nsm_params_init(&p);
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "q1_min", 1.0));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "q1_max", 0.5));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_CONFIG, nsm_params_apply(&p, &cfg));
    TEST_ASSERT_NOT_NULL(strstr(nsm_params_error(&p), "q1_min"));
    nsm_params_init(&p);
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "feedback_hold_ticks", 3));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_CONFIG, nsm_params_apply(&p, &cfg));
    nsm_params_init(&p);
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "r_min", 0.9));
    TEST_ASSERT_EQUAL_INT(NSM_PARAMS_ERR_CONFIG, nsm_params_apply(&p, &cfg));
}

static void test_params_every_preset_with_uncertainty_gives_a_valid_app(void)
{
    static const double scales[] = {0.1, 1.0, 1.9};
    for (int pr = 0; pr < (int)NSM_PRESET_COUNT; pr++) {
        for (size_t s = 0; s < sizeof scales / sizeof scales[0]; s++) {
            for (int law = 0; law <= 3; law++) {
                nsm_app_config cfg;
                nsm_app app;
                nsm_params_init(&p);
                TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "preset", pr));
                TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "est_scale", scales[s]));
                TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_set(&p, "law", law));
                TEST_ASSERT_EQUAL_INT(NSM_PARAMS_OK, nsm_params_apply(&p, &cfg));
                TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_app_init(&app, &cfg));
            }
        }
    }
}

static void test_params_describe_writes_one_line_with_default_and_range(void)
{
    char line[320];
    nsm_params_init(&p);
    TEST_ASSERT_TRUE(nsm_params_describe(&p, nsm_params_index("kd1"), line, sizeof line) > 0);
    TEST_ASSERT_NOT_NULL(strstr(line, "kd1"));
    TEST_ASSERT_NOT_NULL(strstr(line, "18.4"));
    TEST_ASSERT_NOT_NULL(strstr(line, "N*m*s/rad"));
    TEST_ASSERT_NULL(strchr(line, '\n'));
    TEST_ASSERT_EQUAL_INT(-1, nsm_params_describe(&p, NSM_PARAMS_COUNT, line, sizeof line));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_params_defaults_apply_to_exactly_the_default_config);
    RUN_TEST(test_params_defaults_read_as_short_decimals);
    RUN_TEST(test_params_has_every_required_key_once_with_help_and_unit);
    RUN_TEST(test_params_set_get_round_trip_and_apply_converts);
    RUN_TEST(test_params_rejects_unknown_key_and_bad_values_leaving_the_set_unchanged);
    RUN_TEST(test_params_value_below_the_fixed_point_resolution_is_rejected_only_in_fixed);
    RUN_TEST(test_params_preset_reloads_gains_but_keeps_law_and_estimated_lengths);
    RUN_TEST(test_params_est_scale_sets_both_estimated_lengths);
    RUN_TEST(test_params_text_values_accept_numbers_and_names);
    RUN_TEST(test_params_assign_parses_key_equals_value);
    RUN_TEST(test_params_load_text_skips_comments_and_reports_the_bad_line);
    RUN_TEST(test_params_load_file_reads_a_file_and_reports_missing_ones);
    RUN_TEST(test_params_apply_rejects_inconsistent_combinations);
    RUN_TEST(test_params_every_preset_with_uncertainty_gives_a_valid_app);
    RUN_TEST(test_params_describe_writes_one_line_with_default_and_range);
    return UNITY_END();
}
