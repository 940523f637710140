/* Minimal Cortex-M4F startup for QEMU mps2-an386: vector table at 0x0, FPU on, then newlib's _start. */
    .syntax unified
    .cpu cortex-m4
    .thumb

    .section .isr_vector, "a", %progbits
    .align 2
    .global vector_table
vector_table:
    .word __stack_top
    .word Reset_Handler
    .word Default_Handler   /* NMI */
    .word Default_Handler   /* HardFault */
    .word Default_Handler   /* MemManage */
    .word Default_Handler   /* BusFault */
    .word Default_Handler   /* UsageFault */

    .text
    .thumb_func
    .global Reset_Handler
Reset_Handler:
    /* CPACR (0xE000ED88): full access to CP10 and CP11 before any float instruction */
    ldr r0, =0xE000ED88
    ldr r1, [r0]
    orr r1, r1, #(0xF << 20)
    str r1, [r0]
    dsb
    isb
    bl _start
1:  b 1b

    .thumb_func
    .global Default_Handler
Default_Handler:
    b Default_Handler
