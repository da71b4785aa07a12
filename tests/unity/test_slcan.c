/* Unity tests of the SLCAN codec and adapter emulation (firmware/ports/common/slcan.c). */
/* The Makefile links the core and tests/support only: the module under test is compiled in here. */
#include "../../firmware/ports/common/slcan.c"

#include <stdio.h>
#include <string.h>

#include "test_util.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

static int decode_str(const char *s, slcan_frame *f) { return slcan_decode(s, strlen(s), f, NULL); }

static void test_slcan_encode_standard_frame_upper_case(void)
{
    slcan_frame f = {0x201u, 8u, 0u, 0u, {0x01, 0x00, 0x02, 0x00, 0xAB, 0xCD, 0xEF, 0x7F}};
    char buf[SLCAN_FRAME_LINE_MAX];
    TEST_ASSERT_EQUAL_INT(22, slcan_encode(&f, -1, buf, sizeof buf));
    TEST_ASSERT_EQUAL_STRING("t201801000200ABCDEF7F\r", buf);
    f.id = 0x022u;
    f.dlc = 0u;
    TEST_ASSERT_EQUAL_INT(6, slcan_encode(&f, -1, buf, sizeof buf));
    TEST_ASSERT_EQUAL_STRING("t0220\r", buf);
}

static void test_slcan_encode_extended_remote_and_timestamp(void)
{
    slcan_frame f = {0x1ABCDEF0u, 2u, 1u, 0u, {0x12, 0x34}};
    char buf[SLCAN_FRAME_LINE_MAX];
    TEST_ASSERT_TRUE(slcan_encode(&f, -1, buf, sizeof buf) > 0);
    TEST_ASSERT_EQUAL_STRING("T1ABCDEF021234\r", buf);
    f.remote = 1u;
    TEST_ASSERT_TRUE(slcan_encode(&f, -1, buf, sizeof buf) > 0);
    TEST_ASSERT_EQUAL_STRING("R1ABCDEF02\r", buf);
    f.extended = 0u;
    f.id = 0x123u;
    TEST_ASSERT_TRUE(slcan_encode(&f, -1, buf, sizeof buf) > 0);
    TEST_ASSERT_EQUAL_STRING("r1232\r", buf);
    f.remote = 0u;
    TEST_ASSERT_TRUE(slcan_encode(&f, 60000L + 0x1234L, buf, sizeof buf) > 0); /* stamp wraps at 60 s */
    TEST_ASSERT_EQUAL_STRING("t12321234" "1234\r", buf);
}

static void test_slcan_encode_rejects_bad_frames_and_small_buffers(void)
{
    slcan_frame f = {0x800u, 1u, 0u, 0u, {0}};
    char buf[SLCAN_FRAME_LINE_MAX];
    strcpy(buf, "keep");
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_ID, slcan_encode(&f, -1, buf, sizeof buf));
    f.id = 0x7FFu;
    f.dlc = 9u;
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_DLC, slcan_encode(&f, -1, buf, sizeof buf));
    f.dlc = 8u;
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_BUF, slcan_encode(&f, -1, buf, 22u)); /* needs 22 + NUL */
    TEST_ASSERT_EQUAL_STRING("keep", buf);
    TEST_ASSERT_EQUAL_INT(22, slcan_encode(&f, -1, buf, 23u));
    f.extended = 1u;
    f.id = 0x20000000u;
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_ID, slcan_encode(&f, -1, buf, sizeof buf));
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_BUF, slcan_encode(NULL, -1, buf, sizeof buf));
}

static void test_slcan_decode_round_trips_random_frames(void)
{
    uint64_t rng = 0x9E3779B97F4A7C15u;
    for (int n = 0; n < 5000; n++) {
        slcan_frame f, g;
        char buf[SLCAN_FRAME_LINE_MAX];
        long ts = -2;
        int len;
        memset(&f, 0, sizeof f);
        f.extended = (uint8_t)(tu_uniform(&rng, 0, 1) < 0.3);
        f.remote = (uint8_t)(tu_uniform(&rng, 0, 1) < 0.1);
        f.id = (uint32_t)tu_uniform(&rng, 0, f.extended ? 536870912.0 : 2048.0);
        f.dlc = (uint8_t)tu_uniform(&rng, 0, 9);
        if (!f.remote) {
            for (unsigned i = 0; i < f.dlc; i++) f.data[i] = (uint8_t)tu_uniform(&rng, 0, 256);
        }
        len = slcan_encode(&f, (n % 3 == 0) ? (long)(n * 7) : -1, buf, sizeof buf);
        TEST_ASSERT_TRUE(len > 0);
        TEST_ASSERT_EQUAL_INT('\r', buf[len - 1]);
        TEST_ASSERT_EQUAL_INT(SLCAN_OK, slcan_decode(buf, (size_t)len - 1u, &g, &ts));
        TEST_ASSERT_EQUAL_MEMORY(&f, &g, sizeof f);
        TEST_ASSERT_EQUAL_INT((n % 3 == 0) ? (n * 7) % 60000 : -1, (int)ts);
    }
}

static void test_slcan_decode_accepts_lower_and_upper_case_hex(void)
{
    slcan_frame a, b;
    TEST_ASSERT_EQUAL_INT(SLCAN_OK, decode_str("t7af3abcDEF", &a));
    TEST_ASSERT_EQUAL_INT(SLCAN_OK, decode_str("t7AF3ABCDEF", &b));
    TEST_ASSERT_EQUAL_MEMORY(&a, &b, sizeof a);
    TEST_ASSERT_EQUAL_HEX32(0x7AFu, a.id);
    TEST_ASSERT_EQUAL_UINT8(3u, a.dlc);
    TEST_ASSERT_EQUAL_HEX8(0xAB, a.data[0]);
    TEST_ASSERT_EQUAL_HEX8(0xEF, a.data[2]);
    TEST_ASSERT_EQUAL_UINT8(0u, a.extended);
}

static void test_slcan_decode_extended_frame_is_flagged_not_truncated(void)
{
    slcan_frame f;
    TEST_ASSERT_EQUAL_INT(SLCAN_OK, decode_str("T1FFFFFFF1AA", &f));
    TEST_ASSERT_EQUAL_HEX32(0x1FFFFFFFu, f.id);
    TEST_ASSERT_EQUAL_UINT8(1u, f.extended);
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_ID, decode_str("T200000001AA", &f));
    /* An extended line is never read as a standard one: 'T' with an 11-bit-looking id is still 29-bit. */
    TEST_ASSERT_EQUAL_INT(SLCAN_OK, decode_str("T000002010", &f));
    TEST_ASSERT_EQUAL_HEX32(0x201u, f.id);
    TEST_ASSERT_EQUAL_UINT8(1u, f.extended);
}

static void test_slcan_decode_rejects_malformed_lines_and_leaves_output_untouched(void)
{
    slcan_frame f;
    long ts;
    memset(&f, 0xA5, sizeof f);
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_TYPE, slcan_decode("", 0u, &f, NULL));
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_TYPE, decode_str("x1230", &f));
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_TYPE, decode_str("d1230", &f));  /* CAN FD: not supported */
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_LEN, decode_str("t12", &f));
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_LEN, decode_str("t123", &f));
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_DLC, decode_str("t1239", &f));  /* DLC > 8 */
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_DLC, decode_str("t123A", &f));  /* hex DLC (FD style) */
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_DLC, decode_str("t123-", &f));
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_ID, decode_str("t8000", &f));
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_HEX, decode_str("t12G0", &f));
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_HEX, decode_str("t1231GG", &f));
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_HEX, decode_str("t1231 1", &f));
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_LEN, decode_str("t1232AA", &f));    /* too few data digits */
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_LEN, decode_str("t1231AAB", &f));   /* odd extra digit */
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_LEN, decode_str("t1231AABBCC", &f)); /* too many */
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_LEN, decode_str("t1231AA1234", &f)); /* a stamp without *timestamp */
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_LEN, decode_str("r1232AA", &f));     /* remote frames carry no data */
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_HEX, slcan_decode("t1231AAZZZZ", 11u, &f, &ts));
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_HEX, slcan_decode("t1231A\0", 7u, &f, NULL)); /* NUL inside the line */
    TEST_ASSERT_EACH_EQUAL_HEX8(0xA5, &f, sizeof f);
    TEST_ASSERT_EQUAL_INT(SLCAN_ERR_BUF, slcan_decode(NULL, 5u, &f, NULL));
    TEST_ASSERT_EQUAL_STRING("DLC not 0..8", slcan_strerror(SLCAN_ERR_DLC));
}

/* ---- adapter ---- */

static char g_out[512];
static size_t g_out_len;
static slcan_frame g_frames[8];
static unsigned g_nframes;
static int g_full;
static uint8_t g_flags;

static int t_frame(void *ctx, const slcan_frame *f)
{
    (void)ctx;
    if (g_full || g_nframes >= 8u) return -1;
    g_frames[g_nframes++] = *f;
    return 0;
}
static void t_reply(void *ctx, const char *b, size_t n)
{
    (void)ctx;
    TEST_ASSERT_TRUE(g_out_len + n < sizeof g_out);
    memcpy(g_out + g_out_len, b, n);
    g_out_len += n;
    g_out[g_out_len] = '\0';
}
static unsigned g_status_reads;
static uint8_t t_status(void *ctx)
{
    (void)ctx;
    g_status_reads++;
    return g_flags;
}

static slcan_adapter ad;
static const slcan_sink sink = {NULL, t_frame, t_reply, t_status};

static const char *cmd(const char *in)
{
    g_out_len = 0u;
    g_out[0] = '\0';
    slcan_adapter_input(&ad, in, strlen(in), &sink);
    return g_out;
}

static void reset_adapter(void)
{
    slcan_adapter_init(&ad);
    g_nframes = 0u;
    g_full = 0;
    g_flags = 0u;
    g_status_reads = 0u;
}

static void test_slcan_adapter_answers_python_can_open_sequence_like_a_lawicel(void)
{
    reset_adapter();
    /* python-can 4.6 slcanBus(bitrate=1000000): C, S8, "" (no data bitrate), O, then O again. */
    TEST_ASSERT_EQUAL_STRING("\a", cmd("C\r")); /* close while closed: error, like a CANUSB */
    TEST_ASSERT_EQUAL_STRING("\r", cmd("S8\r"));
    TEST_ASSERT_EQUAL_INT(8, ad.bitrate_code);
    TEST_ASSERT_EQUAL_STRING("\r", cmd("\r"));
    TEST_ASSERT_EQUAL_STRING("\r", cmd("O\r"));
    TEST_ASSERT_EQUAL_INT(1, ad.open);
    TEST_ASSERT_EQUAL_STRING("\a", cmd("O\r"));
    TEST_ASSERT_EQUAL_STRING("V0101\r", cmd("V\r"));
    TEST_ASSERT_EQUAL_STRING("NNSM1\r", cmd("N\r"));
    TEST_ASSERT_EQUAL_STRING("\a", cmd("S6\r")); /* bit rate only while closed */
    TEST_ASSERT_EQUAL_STRING("\r", cmd("C\r"));  /* shutdown */
    TEST_ASSERT_EQUAL_INT(0, ad.open);
    TEST_ASSERT_EQUAL_UINT32(9u, ad.cnt.commands);
    TEST_ASSERT_EQUAL_UINT32(3u, ad.cnt.errors);
}

static void test_slcan_adapter_passes_frames_only_while_open_and_not_listen_only(void)
{
    reset_adapter();
    TEST_ASSERT_EQUAL_STRING("\a", cmd("t0212AABB\r"));
    TEST_ASSERT_EQUAL_UINT(0u, g_nframes);
    TEST_ASSERT_EQUAL_STRING("\r", cmd("O\r"));
    TEST_ASSERT_EQUAL_STRING("z\r", cmd("t0212AABB\r"));
    TEST_ASSERT_EQUAL_STRING("Z\r", cmd("T000000211CC\r"));
    TEST_ASSERT_EQUAL_STRING("z\r", cmd("r0210\r"));
    TEST_ASSERT_EQUAL_UINT(3u, g_nframes);
    TEST_ASSERT_EQUAL_HEX32(0x021u, g_frames[0].id);
    TEST_ASSERT_EQUAL_HEX8(0xBB, g_frames[0].data[1]);
    TEST_ASSERT_EQUAL_UINT8(1u, g_frames[1].extended);
    TEST_ASSERT_EQUAL_UINT8(1u, g_frames[2].remote);
    TEST_ASSERT_EQUAL_STRING("\a", cmd("t0219AABB\r")); /* DLC > 8 */
    TEST_ASSERT_EQUAL_STRING("\a", cmd("t02\r"));
    g_full = 1;
    TEST_ASSERT_EQUAL_STRING("\a", cmd("t0210\r")); /* bus queue full */
    g_full = 0;
    TEST_ASSERT_EQUAL_STRING("\r", cmd("C\r"));
    TEST_ASSERT_EQUAL_STRING("\r", cmd("L\r"));
    TEST_ASSERT_EQUAL_STRING("\a", cmd("t0210\r")); /* listen only */
    TEST_ASSERT_EQUAL_UINT(3u, g_nframes);
    TEST_ASSERT_EQUAL_UINT32(3u, ad.cnt.frames);
}

static void test_slcan_adapter_handles_split_input_crlf_and_several_commands_per_read(void)
{
    const char *in = "O\rt1231";
    reset_adapter();
    g_out_len = 0u;
    for (size_t i = 0; i < strlen(in); i++) slcan_adapter_input(&ad, in + i, 1u, &sink);
    TEST_ASSERT_EQUAL_STRING("\r", g_out);
    slcan_adapter_input(&ad, "7f\r\n", 4u, &sink);
    TEST_ASSERT_EQUAL_STRING("\rz\r", g_out);
    TEST_ASSERT_EQUAL_UINT(1u, g_nframes);
    TEST_ASSERT_EQUAL_HEX8(0x7F, g_frames[0].data[0]);
    TEST_ASSERT_EQUAL_STRING("z\rz\rV0101\r", cmd("t0010\r\nt0020\rV\r"));
}

static void test_slcan_adapter_rejects_overlong_unknown_and_fd_commands(void)
{
    char longline[SLCAN_CMD_MAX + 20u];
    reset_adapter();
    memset(longline, 't', sizeof longline);
    longline[sizeof longline - 2u] = '\r';
    longline[sizeof longline - 1u] = '\0';
    TEST_ASSERT_EQUAL_STRING("\r", cmd("O\r"));
    TEST_ASSERT_EQUAL_STRING("\a", cmd(longline));
    TEST_ASSERT_EQUAL_UINT32(1u, ad.cnt.overlong);
    TEST_ASSERT_EQUAL_STRING("z\r", cmd("t0010\r")); /* recovers on the next line */
    TEST_ASSERT_EQUAL_STRING("\a", cmd("Y2\r"));
    TEST_ASSERT_EQUAL_STRING("\a", cmd("d0010\r"));
    TEST_ASSERT_EQUAL_STRING("\a", cmd("Q\r"));
    TEST_ASSERT_EQUAL_STRING("\a", cmd("Ox\r"));
    TEST_ASSERT_EQUAL_STRING("\a", cmd("\a\r"));
}

static void test_slcan_adapter_status_flags_timestamps_and_filters(void)
{
    slcan_frame f = {0x201u, 1u, 0u, 0u, {0x42}};
    char buf[SLCAN_FRAME_LINE_MAX];
    reset_adapter();
    TEST_ASSERT_EQUAL_STRING("\a", cmd("F\r")); /* only while open */
    TEST_ASSERT_EQUAL_INT(0, slcan_adapter_encode_rx(&ad, &f, 5, buf, sizeof buf)); /* closed: nothing */
    TEST_ASSERT_EQUAL_STRING("\r", cmd("Z1\r"));
    TEST_ASSERT_EQUAL_STRING("\a", cmd("Z2\r"));
    TEST_ASSERT_EQUAL_STRING("\r", cmd("M00000000\r"));
    TEST_ASSERT_EQUAL_STRING("\r", cmd("mFFFFFFFF\r"));
    TEST_ASSERT_EQUAL_STRING("\a", cmd("m123\r"));
    TEST_ASSERT_EQUAL_STRING("\r", cmd("s031C\r"));
    TEST_ASSERT_EQUAL_INT(100, ad.bitrate_code);
    TEST_ASSERT_EQUAL_STRING("\r", cmd("O\r"));
    TEST_ASSERT_EQUAL_STRING("\a", cmd("Z0\r")); /* only while closed */
    g_flags = SLCAN_F_RX_FIFO_FULL | SLCAN_F_BUS_ERROR;
    TEST_ASSERT_EQUAL_STRING("F81\r", cmd("F\r"));
    TEST_ASSERT_EQUAL_INT(12, slcan_adapter_encode_rx(&ad, &f, 0x2A, buf, sizeof buf));
    TEST_ASSERT_EQUAL_STRING("t201142002A\r", buf);
    TEST_ASSERT_EQUAL_STRING("\r", cmd("C\r"));
    TEST_ASSERT_EQUAL_STRING("\r", cmd("Z0\r"));
    TEST_ASSERT_EQUAL_STRING("\r", cmd("O\r"));
    TEST_ASSERT_EQUAL_INT(8, slcan_adapter_encode_rx(&ad, &f, 0x2A, buf, sizeof buf));
    TEST_ASSERT_EQUAL_STRING("t201142\r", buf);
}

/* Regression (found by tests/fuzz/fuzz_slcan.c): a rejected F (channel closed, or not a bare "F")
 * used to read the status callback, which clears the flags on the Linux port (slcan_link): an RX
 * overflow was then never reported. The flags are read only by an F that reports them. */
static void test_slcan_adapter_reads_status_flags_only_for_an_answered_f(void)
{
    reset_adapter();
    g_flags = SLCAN_F_RX_FIFO_FULL;
    TEST_ASSERT_EQUAL_STRING("\a", cmd("F\r")); /* closed */
    TEST_ASSERT_EQUAL_STRING("\a", cmd("FFF\r"));
    TEST_ASSERT_EQUAL_UINT(0u, g_status_reads);
    TEST_ASSERT_EQUAL_STRING("\r", cmd("O\r"));
    TEST_ASSERT_EQUAL_STRING("\a", cmd("F0\r")); /* open, malformed */
    TEST_ASSERT_EQUAL_UINT(0u, g_status_reads);
    TEST_ASSERT_EQUAL_STRING("F01\r", cmd("F\r"));
    TEST_ASSERT_EQUAL_UINT(1u, g_status_reads);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_slcan_encode_standard_frame_upper_case);
    RUN_TEST(test_slcan_encode_extended_remote_and_timestamp);
    RUN_TEST(test_slcan_encode_rejects_bad_frames_and_small_buffers);
    RUN_TEST(test_slcan_decode_round_trips_random_frames);
    RUN_TEST(test_slcan_decode_accepts_lower_and_upper_case_hex);
    RUN_TEST(test_slcan_decode_extended_frame_is_flagged_not_truncated);
    RUN_TEST(test_slcan_decode_rejects_malformed_lines_and_leaves_output_untouched);
    RUN_TEST(test_slcan_adapter_answers_python_can_open_sequence_like_a_lawicel);
    RUN_TEST(test_slcan_adapter_passes_frames_only_while_open_and_not_listen_only);
    RUN_TEST(test_slcan_adapter_handles_split_input_crlf_and_several_commands_per_read);
    RUN_TEST(test_slcan_adapter_rejects_overlong_unknown_and_fd_commands);
    RUN_TEST(test_slcan_adapter_status_flags_timestamps_and_filters);
    RUN_TEST(test_slcan_adapter_reads_status_flags_only_for_an_answered_f);
    return UNITY_END();
}
