/**
 * @file slcan.h
 * Lawicel SLCAN (serial-line CAN, the ASCII protocol of CANUSB/CAN232,
 * CANable and most USB-CAN adapters): a pure frame codec and the ADAPTER
 * side of the command protocol, so that a host port can pose as a USB-CAN
 * adapter on a pty or a TCP socket and python-can's `slcan` interface talks
 * to the board as it would through real hardware. No OS includes, no heap.
 *
 * Frame lines (each ends with '\r'; hex digits upper or lower case on input,
 * upper case on output):
 *   tiiil<dd * l>   standard frame, iii = 11-bit id (<= 7FF), l = DLC 0..8
 *   Tiiiiiiiil<dd*l> extended frame, 29-bit id (<= 1FFFFFFF)
 *   riiil / Riiiiiiiil  remote (RTR) frames, no data
 *   followed by 4 hex digits of time stamp (ms, 0..EA5F) when Z1 is on
 *   (adapter -> host only).
 * Adapter commands answered (like a Lawicel CANUSB: '\r' = OK, '\a' = error):
 *   "" (bare '\r') -> '\r';   Sn (n 0..9) / sxxyy -> '\r' while closed, '\a' while open;
 *   O, L (listen only) -> '\r' if closed, '\a' if already open;  C -> '\r' if open, '\a' if closed;
 *   t/r -> "z\r", T/R -> "Z\r" when open and accepted ('\a' when closed, listen-only, malformed
 *   or the bus queue is full);  V -> "V0101\r";  v -> "v0101\r";  N -> "NNSM1\r";
 *   F -> "Fhh\r" status flags (only while open);  Zn (0/1), Mxxxxxxxx, mxxxxxxxx -> '\r' while closed;
 *   anything else (Y CAN FD data rate, d/D/b/B FD frames, unknown letters, overlong lines) -> '\a'.
 * '\n' bytes are ignored, so "\r\n" line ends also work.
 */
#ifndef SLCAN_H
#define SLCAN_H

#include <stddef.h>
#include <stdint.h>

/** Codec return codes (0 ok, negative errors). */
typedef enum {
    SLCAN_OK = 0,
    SLCAN_ERR_TYPE = -1, /**< first character is not t/T/r/R */
    SLCAN_ERR_LEN = -2,  /**< line length does not match the DLC (or too short) */
    SLCAN_ERR_HEX = -3,  /**< a character that must be a hex digit is not one */
    SLCAN_ERR_ID = -4,   /**< id above 0x7FF (standard) or 0x1FFFFFFF (extended) */
    SLCAN_ERR_DLC = -5,  /**< DLC digit not 0..8 */
    SLCAN_ERR_BUF = -6   /**< output buffer too small, or bad argument */
} slcan_err;

/** Longest frame line with time stamp and '\r' ("T" + 8 + 1 + 16 + 4 + '\r'), plus a NUL. */
#define SLCAN_FRAME_LINE_MAX 32u
/** Longest command line the adapter accepts (without '\r'); longer lines are answered with '\a'. */
#define SLCAN_CMD_MAX 40u

/** A CAN frame as SLCAN carries it. */
typedef struct {
    uint32_t id;       /**< 11-bit (extended = 0) or 29-bit identifier */
    uint8_t dlc;       /**< 0..8 */
    uint8_t extended;  /**< 1: 29-bit id ('T'/'R') */
    uint8_t remote;    /**< 1: remote frame ('r'/'R'), no data */
    uint8_t data[8];
} slcan_frame;

/** Encode f as a line ending in '\r' (NUL-terminated) into buf; timestamp_ms < 0: none, else
 *  (timestamp_ms % 60000) as 4 hex digits. Returns the line length (without the NUL), or
 *  SLCAN_ERR_ID / SLCAN_ERR_DLC / SLCAN_ERR_BUF (buf untouched unless it fits). */
int slcan_encode(const slcan_frame *f, long timestamp_ms, char *buf, size_t len);
/** Decode one frame line of len characters, without its '\r'. *timestamp_ms = the 4-digit stamp,
 *  or -1 if the line has none (may be NULL: then a stamp is SLCAN_ERR_LEN). Returns SLCAN_OK or a
 *  negative slcan_err; *f is written only on success. */
int slcan_decode(const char *line, size_t len, slcan_frame *f, long *timestamp_ms);
/** Name of a slcan_err ("ok", "not a frame", ...). */
const char *slcan_strerror(int err);

/** Lawicel status flags (F command). */
#define SLCAN_F_RX_FIFO_FULL 0x01u
#define SLCAN_F_TX_FIFO_FULL 0x02u
#define SLCAN_F_ERROR_WARNING 0x04u
#define SLCAN_F_DATA_OVERRUN 0x08u
#define SLCAN_F_ERROR_PASSIVE 0x20u
#define SLCAN_F_ARBITRATION_LOST 0x40u
#define SLCAN_F_BUS_ERROR 0x80u

/** What the adapter does with the host's input: callbacks of the port. */
typedef struct {
    void *ctx;
    /** A frame the host transmits onto the bus; return 0 if taken, < 0 if the bus queue is full. */
    int (*frame)(void *ctx, const slcan_frame *f);
    /** Bytes to send back to the host (replies). */
    void (*reply)(void *ctx, const char *bytes, size_t n);
    /** Current SLCAN_F_* flags (F command); may be NULL (flags 0). */
    uint8_t (*status)(void *ctx);
} slcan_sink;

/** Counters of an adapter session. */
typedef struct {
    uint32_t commands;     /**< lines processed */
    uint32_t frames;       /**< frames accepted from the host */
    uint32_t errors;       /**< lines answered with '\a' */
    uint32_t overlong;     /**< lines longer than SLCAN_CMD_MAX */
} slcan_adapter_counters;

/** Adapter-side session state (caller-allocated). */
typedef struct {
    char line[SLCAN_CMD_MAX + 1u];
    size_t len;
    int overflow;       /**< the current line exceeded SLCAN_CMD_MAX */
    int open;           /**< channel open (O or L) */
    int listen_only;    /**< opened with L */
    int timestamps;     /**< Z1: frames to the host carry a time stamp */
    int bitrate_code;   /**< last Sn (0..9), -1 if none, 100 for sxxyy */
    slcan_adapter_counters cnt;
} slcan_adapter;

/** Reset a session: closed, no time stamps, empty line, counters 0. */
void slcan_adapter_init(slcan_adapter *a);
/** Feed n bytes received from the host; each complete command is executed through sink. */
void slcan_adapter_input(slcan_adapter *a, const char *bytes, size_t n, const slcan_sink *sink);
/** Encode a bus frame for the host (with a time stamp if Z1 is on). Returns the line length, 0 if the
 *  channel is closed (a closed adapter forwards nothing), or a negative slcan_err. */
int slcan_adapter_encode_rx(const slcan_adapter *a, const slcan_frame *f, long timestamp_ms, char *buf, size_t len);

#endif /* SLCAN_H */
