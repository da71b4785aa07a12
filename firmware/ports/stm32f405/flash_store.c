/*
 * The configuration store of the STM32F405 port (nsm_hal_store_* of nsm_hal.h): slot A at the start of flash
 * sector 10 (0x080C0000), slot B of sector 11 (0x080E0000), 128 KiB each, reserved by stm32f405.ld; the record
 * (nsm_cfgstore.h) uses the first STORE_WORDS words. Erase and program go through the FLASH registers (RM0090
 * rev 19, 3.6: unlock with KEY1 / KEY2, PSIZE x32, SER + SNB + STRT for a sector, PG for a word, wait BSY).
 * The flash is single-bank: while a sector erases (~1-2 s, datasheet max 4 s at x32) every fetch from flash
 * stalls, the tick interrupt included. The core erases only for a SAVE with the drives IDLE (nsm_board.c);
 * the IWDG gets a long timeout across it (board_watchdog_long) and the missed periods are not overruns
 * (board_store_stalled_take). The data cache is reset after each erase so reads see the erased words.
 */
#include <stdint.h>

#include "board.h"
#include "nsm_hal.h"
#include "stm32f405_regs.h"

/** Words of each slot the record may use (1 KiB). */
#define STORE_WORDS 256u
/** Flash sectors of slot A and B (RM0090 table 5: sectors 10, 11 are 128 KiB at 0x080C0000 / 0x080E0000). */
#define STORE_SECTOR_A 10u
#define STORE_SECTOR_B 11u
/** FLASH_CR.PSIZE for 32-bit parallelism (VDD 2.7..3.6 V). */
#define PSIZE_X32 2u
/** Bounds of the BSY waits, loop iterations (the CPU stalls during the operation anyway). */
#define WAIT_ERASE 200000000u
#define WAIT_PROGRAM 100000u

#define SR_ERRORS                                                                                                      \
    (FLASH_SR_OPERR_Msk | FLASH_SR_WRPERR_Msk | FLASH_SR_PGAERR_Msk | FLASH_SR_PGPERR_Msk | FLASH_SR_PGSERR_Msk)

extern const uint32_t nsm_store_a[], nsm_store_b[]; /* stm32f405.ld */

static volatile uint32_t s_stalled;

static volatile const uint32_t *slot_base(uint32_t slot) { return slot == 0u ? nsm_store_a : nsm_store_b; }

static int wait_idle(uint32_t bound)
{
    for (uint32_t i = 0; i < bound && (FLASH_SR & FLASH_SR_BSY_Msk) != 0u; i++) {}
    return (FLASH_SR & FLASH_SR_BSY_Msk) != 0u ? -1 : 0;
}

static int unlock(void)
{
    if (wait_idle(WAIT_PROGRAM) != 0) return -1;
    if ((FLASH_CR & FLASH_CR_LOCK_Msk) != 0u) {
        FLASH_KEYR = FLASH_KEY1;
        FLASH_KEYR = FLASH_KEY2;
    }
    FLASH_SR = SR_ERRORS | FLASH_SR_EOP_Msk; /* rc_w1: clear old flags */
    return (FLASH_CR & FLASH_CR_LOCK_Msk) != 0u ? -1 : 0;
}

static void lock(void) { FLASH_CR = FLASH_CR_LOCK_Msk; }

static void dcache_reset(void)
{
    uint32_t acr = FLASH_ACR;
    FLASH_ACR = acr & ~FLASH_ACR_DCEN_Msk;
    FLASH_ACR = (acr & ~FLASH_ACR_DCEN_Msk) | FLASH_ACR_DCRST_Msk;
    FLASH_ACR = acr & ~FLASH_ACR_DCRST_Msk;
}

uint32_t nsm_hal_store_words(void) { return STORE_WORDS; }

int nsm_hal_store_erase(uint32_t slot)
{
    int rc;
    uint32_t i;
    volatile const uint32_t *p;
    if (slot >= NSM_HAL_STORE_SLOTS) return -1;
    if (unlock() != 0) {
        lock();
        return -1;
    }
    board_watchdog_long(1);
    FLASH_CR = (PSIZE_X32 << FLASH_CR_PSIZE_Pos) | FLASH_CR_SER_Msk |
               ((slot == 0u ? STORE_SECTOR_A : STORE_SECTOR_B) << FLASH_CR_SNB_Pos);
    FLASH_CR |= FLASH_CR_STRT_Msk;
    rc = wait_idle(WAIT_ERASE);
    if ((FLASH_SR & SR_ERRORS) != 0u) rc = -1;
    lock();
    board_watchdog_long(0);
    dcache_reset();
    s_stalled = 1u;
    p = slot_base(slot);
    for (i = 0; i < STORE_WORDS && rc == 0; i++) {
        if (p[i] != 0xFFFFFFFFu) rc = -1; /* not erased (or an emulator without the FLASH interface) */
    }
    return rc;
}

int nsm_hal_store_program(uint32_t slot, uint32_t word, uint32_t value)
{
    int rc;
    uint32_t back = 0u;
    volatile uint32_t *p;
    if (slot >= NSM_HAL_STORE_SLOTS || word >= STORE_WORDS) return -1;
    if (unlock() != 0) {
        lock();
        return -1;
    }
    /* the slot's flash word, written through the programming interface (the CR's PG bit set) */
    p = (volatile uint32_t *)(uintptr_t)&slot_base(slot)[word];
    FLASH_CR = (PSIZE_X32 << FLASH_CR_PSIZE_Pos) | FLASH_CR_PG_Msk;
    *p = value;
    rc = wait_idle(WAIT_PROGRAM);
    if ((FLASH_SR & SR_ERRORS) != 0u) rc = -1;
    lock();
    dcache_reset();
    s_stalled = 1u;
    if (rc == 0 && (nsm_hal_store_read(slot, word, &back) != 0 || back != value)) rc = -1; /* read back */
    return rc;
}

int nsm_hal_store_read(uint32_t slot, uint32_t word, uint32_t *value)
{
    if (slot >= NSM_HAL_STORE_SLOTS || word >= STORE_WORDS || value == 0) return -1;
    *value = slot_base(slot)[word];
    return 0;
}

int board_store_stalled_peek(void) { return s_stalled != 0u; }

int board_store_stalled_take(void)
{
    int was = s_stalled != 0u;
    s_stalled = 0u;
    return was;
}
