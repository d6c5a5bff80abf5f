//! ST Nucleo-F446RE: USART2 (PA2 TX, PA3 RX, AF7) on the ST-LINK virtual
//! COM port, 115200 8N1 from the 16 MHz HSI (the reset clock). The host sees
//! it as `/dev/ttyACM0`. No semihosting: logs are dropped and a fatal error
//! resets the chip.
//!
//! Reception is interrupt-driven into a ring buffer: the USART holds a single
//! byte, and a step takes tens of milliseconds at 16 MHz, so bytes that
//! arrive meanwhile (a retry, the next request) are kept, not overrun.
//!
//! Registers per RM0390 (STM32F446 reference manual).

use core::cell::RefCell;
use core::ptr::{read_volatile, write_volatile};

use cortex_m::interrupt::Mutex;
use heapless::Deque;

/// Received bytes not yet read by the main loop (two largest request frames).
static RX: Mutex<RefCell<Deque<u8, 1024>>> = Mutex::new(RefCell::new(Deque::new()));

const RCC: usize = 0x4002_3800;
const RCC_AHB1ENR: usize = RCC + 0x30;
const RCC_APB1ENR: usize = RCC + 0x40;
const GPIOA: usize = 0x4002_0000;
const GPIOA_MODER: usize = GPIOA + 0x00;
const GPIOA_AFRL: usize = GPIOA + 0x20;
const USART2: usize = 0x4000_4400;
const USART_SR: usize = USART2 + 0x00;
const USART_DR: usize = USART2 + 0x04;
const USART_BRR: usize = USART2 + 0x08;
const USART_CR1: usize = USART2 + 0x0C;
const SR_RXNE: u32 = 1 << 5;
const SR_TXE: u32 = 1 << 7;
/// UE | RXNEIE | TE | RE.
const CR1_ENABLE: u32 = (1 << 13) | (1 << 5) | (1 << 3) | (1 << 2);
/// 16 MHz / (16 * 115200) = 8.68: mantissa 8, fraction 11.
const BRR_115200_AT_16MHZ: u32 = (8 << 4) | 11;
/// USART2 global interrupt.
const USART2_IRQ: u16 = 38;

/// Board name reported in logs.
pub const NAME: &str = "nucleo-f446re";

fn rd(addr: usize) -> u32 {
    // SAFETY: every address used here is a documented peripheral register.
    unsafe { read_volatile(addr as *const u32) }
}

fn wr(addr: usize, value: u32) {
    // SAFETY: as in `rd`; this firmware is the registers' only user.
    unsafe { write_volatile(addr as *mut u32, value) }
}

#[derive(Clone, Copy)]
struct Irq(u16);

// SAFETY: 38 is USART2 on the STM32F446.
unsafe impl cortex_m::interrupt::InterruptNumber for Irq {
    fn number(self) -> u16 {
        self.0
    }
}

/// Clocks, pins and USART2.
pub fn init() {
    wr(RCC_AHB1ENR, rd(RCC_AHB1ENR) | 1);
    wr(RCC_APB1ENR, rd(RCC_APB1ENR) | (1 << 17));
    // PA2, PA3: alternate function 7.
    wr(
        GPIOA_MODER,
        (rd(GPIOA_MODER) & !(0b1111 << 4)) | (0b1010 << 4),
    );
    wr(GPIOA_AFRL, (rd(GPIOA_AFRL) & !(0xFF << 8)) | (0x77 << 8));
    wr(USART_BRR, BRR_115200_AT_16MHZ);
    wr(USART_CR1, CR1_ENABLE);
    // SAFETY: no critical section is active during init.
    unsafe { cortex_m::peripheral::NVIC::unmask(Irq(USART2_IRQ)) };
}

/// One received byte, if any.
pub fn read_byte() -> Option<u8> {
    cortex_m::interrupt::free(|cs| RX.borrow(cs).borrow_mut().pop_front())
}

/// Sends `bytes`.
pub fn write(bytes: &[u8]) {
    for &b in bytes {
        while rd(USART_SR) & SR_TXE == 0 {}
        wr(USART_DR, u32::from(b));
    }
}

/// Sleeps until a byte arrives. The check and the `wfi` run with interrupts
/// masked, so a byte that lands between them still wakes the core (a pending
/// interrupt ends `wfi` even when masked).
pub fn wait_for_event() {
    cortex_m::interrupt::free(|cs| {
        if RX.borrow(cs).borrow().is_empty() {
            cortex_m::asm::wfi();
        }
    });
}

/// Call from the `DefaultHandler`: moves the received byte into the ring
/// (reading DR clears RXNE and an overrun). A full ring drops the byte; the
/// host's CRC and retry recover from that.
pub fn on_irq(irqn: i16) {
    if irqn == USART2_IRQ as i16 {
        while rd(USART_SR) & SR_RXNE != 0 {
            let byte = rd(USART_DR) as u8;
            cortex_m::interrupt::free(|cs| {
                let _ = RX.borrow(cs).borrow_mut().push_back(byte);
            });
        }
    }
}

/// Logs are dropped on this board (no debugger console).
pub fn log(_args: core::fmt::Arguments) {}

/// Resets the chip.
pub fn fatal(_code: u32) -> ! {
    cortex_m::peripheral::SCB::sys_reset()
}
