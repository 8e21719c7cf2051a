/* encoders_k64f.c - the two wheel encoders of the odometry (2.6). Right wheel: FTM2 quadrature
 * decoder on PTB18/PTB19 (the only QD pins on the FRDM-K64F headers), 16-bit counter extended
 * with encoder_extend16. Left wheel: PTB2/PTB3 (Arduino A0/A1) interrupting on both edges of
 * both phases, decoded x4 in software. Wiring and limits: README.md. */
#include "k64f_regs.h"
#include "board_k64f.h"
#include "board_config.h"
#include "quad_encoder.h"

#define ENC_L_PIN_A 2u
#define ENC_L_PIN_B 3u

static quad_hw_t g_right;
static quad_sw_t g_left;

static uint8_t pin(uint32_t pdir, uint32_t n)
{
    return (uint8_t)((pdir >> n) & 1u);
}

void k64f_encoders_init(void)
{
    uint32_t pdir;
    REG32(SIM_SCGC5) |= 1u << 10;                  /* PORTB */
    REG32(SIM_SCGC6) |= 1u << 26;                  /* FTM2 */
    /* Open-collector encoder outputs, as on the left wheel: the pull-ups are needed or FTM2's
     * inputs float (K64 RM 11.5.1 PCR PE/PS). */
    REG32(PORT_PCR(PORT_B, 18)) = PCR_MUX(6) | PCR_PE | PCR_PS;    /* FTM2_QD_PHA */
    REG32(PORT_PCR(PORT_B, 19)) = PCR_MUX(6) | PCR_PE | PCR_PS;    /* FTM2_QD_PHB */
    REG32(FTM_MODE(FTM2_BASE)) = 0x05u;            /* WPDIS | FTMEN */
    REG32(FTM_CNTIN(FTM2_BASE)) = 0u;
    REG32(FTM_MOD(FTM2_BASE)) = 0xFFFFu;
    REG32(FTM_CNT(FTM2_BASE)) = 0u;                /* any write loads CNTIN */
    REG32(FTM_FILTER(FTM2_BASE)) = 0x44u;          /* CH0FVAL = CH1FVAL = 4: glitch filter */
    REG32(FTM_QDCTRL(FTM2_BASE)) = 0xC1u;          /* PHAFLTREN | PHBFLTREN | QUADEN, A/B mode */
    quad_hw_init(&g_right, (uint16_t)REG32(FTM_CNT(FTM2_BASE)), BOARD_ENCODER_RIGHT_SIGN);

    /* GPIO inputs with pull-ups (open-collector encoder outputs), interrupt on either edge. */
    REG32(PORT_PCR(PORT_B, ENC_L_PIN_A)) = PCR_MUX(1) | PCR_IRQC(0xB) | PCR_PE | PCR_PS | PCR_ISF;
    REG32(PORT_PCR(PORT_B, ENC_L_PIN_B)) = PCR_MUX(1) | PCR_IRQC(0xB) | PCR_PE | PCR_PS | PCR_ISF;
    REG32(GPIO_PDDR(PORT_B)) &= ~((1u << ENC_L_PIN_A) | (1u << ENC_L_PIN_B));
    pdir = REG32(GPIO_PDIR(PORT_B));
    quad_sw_init(&g_left, pin(pdir, ENC_L_PIN_A), pin(pdir, ENC_L_PIN_B), BOARD_ENCODER_LEFT_SIGN);
    REG8(NVIC_IPR(IRQ_PORTB)) = 0x00u;             /* highest: an edge must not be missed */
    REG32(NVIC_ISER(IRQ_PORTB / 32)) = 1u << (IRQ_PORTB % 32);
}

void PORTB_IRQHandler(void);
void PORTB_IRQHandler(void)
{
    uint32_t isf = REG32(PORT_ISFR(PORT_B));
    uint32_t pdir;
    REG32(PORT_ISFR(PORT_B)) = isf;                /* write 1 to clear */
    pdir = REG32(GPIO_PDIR(PORT_B));
    quad_sw_edge(&g_left, pin(pdir, ENC_L_PIN_A), pin(pdir, ENC_L_PIN_B));
}

void k64f_encoders_read(encoder_sample_t *enc)
{
    enc->right_counts = quad_hw_update(&g_right, (uint16_t)(REG32(FTM_CNT(FTM2_BASE)) & 0xFFFFu));
    enc->left_counts = quad_sw_count(&g_left);
}

uint32_t k64f_encoder_sw_errors(void)
{
    return g_left.errors;
}
