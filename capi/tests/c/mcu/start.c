/* Start-up and I/O for running tests/c/step.c bare metal under QEMU (mps2-an500,
 * Cortex-M7): vector table, reset (FPU on, .data copied, .bss zeroed), semihosting output
 * and exit (QEMU's exit status: 0 for success, 1 otherwise), fault handler, and the model
 * linked in from the file named by -DVXS_TEST_MODEL_PATH. */
#include <stdint.h>

#define STR2(x) #x
#define STR(x) STR2(x)

__asm__(".section .rodata.vxs_test_model,\"a\"\n"
        ".balign 16\n"
        ".global vxs_test_model\n"
        "vxs_test_model:\n"
        ".incbin \"" STR(VXS_TEST_MODEL_PATH) "\"\n"
        ".global vxs_test_model_end\n"
        "vxs_test_model_end:\n"
        ".previous\n");

int main(void);
extern uint32_t _estack, _sidata, _sdata, _edata, _sbss, _ebss;

static int semihost(int op, const void *arg) {
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void vxs_test_write(const char *s) { semihost(0x04, s); } /* SYS_WRITE0 */

void vxs_test_exit(int status) {
    /* SYS_EXIT: ADP_Stopped_ApplicationExit, or ADP_Stopped_RunTimeErrorUnknown. */
    semihost(0x18, (const void *)(uintptr_t)(status == 0 ? 0x20026 : 0x20023));
    for (;;) {
    }
}

static void fault(void) {
    vxs_test_write("FAIL fault (HardFault, MemManage, BusFault or UsageFault)\n");
    vxs_test_exit(1);
}

void vxs_reset(void) {
    /* CPACR: full access to CP10/CP11 (the FPU) before any float instruction. */
    *(volatile uint32_t *)0xE000ED88 |= 0xFu << 20;
    __asm__ volatile("dsb\n isb" ::: "memory");
    for (uint32_t *s = &_sidata, *d = &_sdata; d < &_edata;) *d++ = *s++;
    for (uint32_t *d = &_sbss; d < &_ebss;) *d++ = 0;
    vxs_test_exit(main());
}

__attribute__((section(".vectors"), used)) static const void *const vectors[16] = {
    &_estack, (const void *)vxs_reset, (const void *)fault, (const void *)fault,
    (const void *)fault, (const void *)fault, (const void *)fault,
};
